#include "tests/support/calculix.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

namespace prestretch::testing {

bool ccx_available() { return std::system("command -v ccx > /dev/null 2>&1") == 0; }

CcxResult run_ccx(const CcxModel& m, const std::filesystem::path& workdir) {
  CcxResult res;
  const fe::Mesh& mesh = *m.mesh;
  std::filesystem::create_directories(workdir);
  // Nodes: Tet4 node a is CalculiX node a + 1; edge midpoints follow.
  Eigen::Matrix3Xd nodes = mesh.nodes;
  std::map<std::pair<int, int>, int> midside;
  auto mid = [&](int a, int b) {
    const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
    auto it = midside.find(key);
    if (it != midside.end()) return it->second;
    const int id = static_cast<int>(nodes.cols());
    nodes.conservativeResize(3, id + 1);
    nodes.col(id) = 0.5 * (mesh.nodes.col(a) + mesh.nodes.col(b));
    midside.emplace(key, id);
    return id;
  };
  std::vector<std::array<int, 10>> elements;
  for (const auto& t : mesh.tets) {
    std::array<int, 10> e{t[0], t[1], t[2], t[3], -1, -1, -1, -1, -1, -1};
    if (m.quadratic) {
      // C3D10 node order: corners 1-4, then edges 1-2, 2-3, 3-1, 1-4, 2-4, 3-4.
      e[4] = mid(t[0], t[1]);
      e[5] = mid(t[1], t[2]);
      e[6] = mid(t[2], t[0]);
      e[7] = mid(t[0], t[3]);
      e[8] = mid(t[1], t[3]);
      e[9] = mid(t[2], t[3]);
    }
    elements.push_back(e);
  }
  // Consistent nodal forces of a uniform traction: 3-node triangle A/3 per corner; 6-node
  // triangle 0 at the corners and A/3 per midside node.
  std::map<int, Eigen::Vector3d> force;
  auto add_force = [&](int node, const Eigen::Vector3d& f) {
    force.try_emplace(node, Eigen::Vector3d::Zero()).first->second += f;   // Eigen does not zero-initialize
  };
  for (const auto& f : m.loaded_faces) {
    const double area = 0.5 * (mesh.nodes.col(f[1]) - mesh.nodes.col(f[0]))
                                  .cross(mesh.nodes.col(f[2]) - mesh.nodes.col(f[0]))
                                  .norm();
    const Eigen::Vector3d share = m.traction * area / 3.0;
    if (m.quadratic) {
      for (int k = 0; k < 3; ++k) {
        auto it = midside.find({std::min(f[k], f[(k + 1) % 3]), std::max(f[k], f[(k + 1) % 3])});
        if (it == midside.end()) {
          res.message = "loaded face is not a face of the mesh";
          return res;
        }
        add_force(it->second, share);
      }
    } else {
      for (int k = 0; k < 3; ++k) add_force(f[k], share);
    }
  }
  std::ostringstream inp;
  inp.precision(17);
  inp << "*HEADING\nprestretch reference model\n*NODE, NSET=NALL\n";
  for (int i = 0; i < nodes.cols(); ++i)
    inp << i + 1 << ", " << nodes(0, i) << ", " << nodes(1, i) << ", " << nodes(2, i) << "\n";
  inp << "*ELEMENT, TYPE=" << (m.quadratic ? "C3D10" : "C3D4") << ", ELSET=EALL\n";
  for (std::size_t e = 0; e < elements.size(); ++e) {
    inp << e + 1;
    const int n = m.quadratic ? 10 : 4;
    for (int k = 0; k < n; ++k) inp << ", " << elements[e][k] + 1;
    inp << "\n";
  }
  auto write_set = [&](const char* name, const std::vector<int>& ids) {
    inp << "*NSET, NSET=" << name << "\n";
    for (std::size_t i = 0; i < ids.size(); ++i) inp << ids[i] + 1 << (i % 8 == 7 || i + 1 == ids.size() ? "\n" : ", ");
  };
  // A midside node is clamped with the two corners of its edge (edges of the clamped face).
  std::vector<int> clamped = m.clamped_nodes;
  {
    std::vector<char> is_clamped(mesh.num_nodes(), 0);
    for (int a : m.clamped_nodes) is_clamped[a] = 1;
    for (const auto& [edge, id] : midside)
      if (is_clamped[edge.first] && is_clamped[edge.second]) clamped.push_back(id);
  }
  write_set("FIXED", clamped);
  write_set("PRINTED", m.print_nodes);
  inp << "*MATERIAL, NAME=MR\n*HYPERELASTIC, MOONEY-RIVLIN\n"
      << m.C10 << ", " << m.C01 << ", " << m.D1 << "\n"
      << "*SOLID SECTION, ELSET=EALL, MATERIAL=MR\n"
      << "*STEP, NLGEOM, INC=1000\n*STATIC, DIRECT\n"
      << 1.0 / m.increments << ", 1.0\n"
      << "*BOUNDARY\nFIXED, 1, 3\n" << (m.fix_all_z ? "NALL, 3, 3\n" : "") << "*CLOAD\n";
  for (const auto& [node, f] : force)
    for (int c = 0; c < 3; ++c)
      if (f[c] != 0.0) inp << node + 1 << ", " << c + 1 << ", " << f[c] << "\n";
  inp << "*NODE PRINT, NSET=PRINTED\nU\n*END STEP\n";
  {
    std::ofstream out(workdir / "job.inp");
    out << inp.str();
  }
  res.nodes = static_cast<int>(nodes.cols());
  res.elements = static_cast<int>(elements.size());
  const auto t0 = std::chrono::steady_clock::now();
  const std::string cmd = "cd '" + workdir.string() + "' && OMP_NUM_THREADS=2 ccx job > ccx.log 2>&1";
  const int rc = std::system(cmd.c_str());
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  auto tail = [&] {
    std::ifstream log(workdir / "ccx.log");
    std::string all((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    return all.size() > 2000 ? all.substr(all.size() - 2000) : all;
  };
  if (rc != 0) {
    res.message = "ccx failed (status " + std::to_string(rc) + "): " + tail();
    return res;
  }
  // The last "displacements (vx,vy,vz) for set PRINTED and time ..." block.
  std::ifstream dat(workdir / "job.dat");
  std::string line;
  std::map<int, Eigen::Vector3d> last;
  bool in_block = false;
  while (std::getline(dat, line)) {
    if (line.find("displacements") != std::string::npos) {
      in_block = true;
      last.clear();
      continue;
    }
    if (!in_block) continue;
    std::istringstream is(line);
    int id;
    double u, v, w;
    if (is >> id >> u >> v >> w) last[id] = Eigen::Vector3d(u, v, w);
  }
  for (int n : m.print_nodes) {
    const auto it = last.find(n + 1);
    if (it == last.end()) {
      res.message = "node " + std::to_string(n + 1) + " missing in job.dat: " + tail();
      return res;
    }
    res.displacement.push_back(it->second);
  }
  res.ok = true;
  return res;
}

}  // namespace prestretch::testing
