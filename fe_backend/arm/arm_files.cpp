#include "fe_backend/arm/arm_files.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "doe/table.hpp"
#include "fe_backend/arm/geometry.hpp"
#include "fe_backend/fe/vtu.hpp"

namespace prestretch::arm {

namespace {
constexpr double kPi = 3.14159265358979323846;

// Full precision, locale independent enough for %.17g.
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

struct Counts {
  std::string name;
  int tets = 0, nodes = 0, tendon = 0, transition = 0, belly = 0;
};

std::vector<Counts> count_tets(const ArmModel& model) {
  const auto& mesh = model.mesh;
  std::vector<Counts> rows;
  for (const auto& m : model.muscles) {
    Counts c{m.name};
    std::array<int, 5> region{};
    for (int p = 0; p < 5; ++p) region[p] = mesh.region(m.region(region_parts()[p]));
    std::set<int> nodes;
    for (int e = 0; e < mesh.num_tets(); ++e) {
      const int r = mesh.tet_region[e];
      const auto it = std::find(region.begin(), region.end(), r);
      if (it == region.end()) continue;
      const int p = static_cast<int>(it - region.begin());
      ++c.tets;
      if (p == 0 || p == 4) ++c.tendon;
      else if (p == 1 || p == 3) ++c.transition;
      else ++c.belly;
      nodes.insert(mesh.tets[e].begin(), mesh.tets[e].end());
    }
    c.nodes = static_cast<int>(nodes.size());
    rows.push_back(c);
  }
  return rows;
}
}  // namespace

std::string tet_count_table(const ArmModel& model) {
  const auto rows = count_tets(model);
  std::ostringstream os;
  char line[160];
  std::snprintf(line, sizeof line, "%-16s %9s %9s %9s %11s %9s\n", "muscle", "tets", "nodes", "tendon", "transition",
                "belly");
  os << line;
  Counts total{"total"};
  for (const auto& r : rows) {
    std::snprintf(line, sizeof line, "%-16s %9d %9d %9d %11d %9d\n", r.name.c_str(), r.tets, r.nodes, r.tendon,
                  r.transition, r.belly);
    os << line;
    total.tets += r.tets;
    total.nodes += r.nodes;
    total.tendon += r.tendon;
    total.transition += r.transition;
    total.belly += r.belly;
  }
  std::snprintf(line, sizeof line, "%-16s %9d %9d %9d %11d %9d\n", "total", total.tets, total.nodes, total.tendon,
                total.transition, total.belly);
  os << line;
  return os.str();
}

nlohmann::json tet_count_json(const ArmModel& model) {
  nlohmann::json muscles = nlohmann::json::array();
  int tets = 0, nodes = 0;
  for (const auto& r : count_tets(model)) {
    muscles.push_back({{"muscle", r.name}, {"tets", r.tets}, {"nodes", r.nodes}, {"tendon", r.tendon},
                       {"transition", r.transition}, {"belly", r.belly}});
    tets += r.tets;
    nodes += r.nodes;
  }
  return {{"muscles", muscles}, {"total_tets", tets}, {"total_nodes", nodes},
          {"mesh_tets", model.mesh.num_tets()}, {"mesh_nodes", model.mesh.num_nodes()}};
}

std::string gmsh_text(const fe::Mesh& mesh) {
  // Surface entities: triangles grouped by the set of face-set names that contain them.
  std::vector<std::string> face_names;
  for (const auto& [name, faces] : mesh.face_sets)
    if (!faces.empty()) face_names.push_back(name);
  std::map<std::array<int, 3>, std::pair<std::array<int, 3>, std::vector<int>>> tri_groups;   // key -> (tri, names)
  for (std::size_t k = 0; k < face_names.size(); ++k)
    for (const auto& f : mesh.face_sets.at(face_names[k])) {
      std::array<int, 3> key = f;
      std::sort(key.begin(), key.end());
      auto& entry = tri_groups[key];
      if (entry.second.empty()) entry.first = f;
      if (entry.second.empty() || entry.second.back() != static_cast<int>(k)) entry.second.push_back(static_cast<int>(k));
    }
  std::map<std::vector<int>, std::vector<std::array<int, 3>>> surfaces;   // names -> triangles
  std::vector<std::vector<int>> surface_order;
  for (const auto& [key, entry] : tri_groups) {
    auto [it, inserted] = surfaces.emplace(entry.second, std::vector<std::array<int, 3>>{});
    if (inserted) surface_order.push_back(entry.second);
    it->second.push_back(entry.first);
  }
  // Node sets without a face set of their own name: point groups.
  std::vector<std::string> point_sets;
  for (const auto& [name, set] : mesh.node_sets) {
    const auto it = mesh.face_sets.find(name);
    if (set.empty()) continue;
    bool covered = false;
    if (it != mesh.face_sets.end() && !it->second.empty()) {
      std::vector<int> nodes;
      for (const auto& f : it->second) nodes.insert(nodes.end(), f.begin(), f.end());
      std::sort(nodes.begin(), nodes.end());
      nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
      covered = nodes == set;
    }
    if (!covered) point_sets.push_back(name);
  }
  // Contiguous runs of tets of one region (preserves the tet order on reading).
  struct Run { int region, begin, end; };
  std::vector<Run> runs;
  for (int e = 0; e < mesh.num_tets(); ++e) {
    if (runs.empty() || runs.back().region != mesh.tet_region[e]) runs.push_back({mesh.tet_region[e], e, e});
    runs.back().end = e + 1;
  }
  const int nr = static_cast<int>(mesh.region_names.size());
  const int nf = static_cast<int>(face_names.size());
  const int np = static_cast<int>(point_sets.size());
  const Eigen::Vector3d lo = mesh.nodes.rowwise().minCoeff(), hi = mesh.nodes.rowwise().maxCoeff();
  const std::string box = num(lo.x()) + " " + num(lo.y()) + " " + num(lo.z()) + " " + num(hi.x()) + " " +
                          num(hi.y()) + " " + num(hi.z());

  std::ostringstream os;
  os << "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
  os << "$PhysicalNames\n" << nr + nf + np << "\n";
  for (int r = 0; r < nr; ++r) os << "3 " << r + 1 << " \"" << mesh.region_names[r] << "\"\n";
  for (int k = 0; k < nf; ++k) os << "2 " << k + 1 << " \"" << face_names[k] << "\"\n";
  for (int k = 0; k < np; ++k) os << "0 " << k + 1 << " \"" << point_sets[k] << "\"\n";
  os << "$EndPhysicalNames\n";
  // Entities: point k+1 per point group; surface s+1 per triangle group; volume r+1 per region.
  os << "$Entities\n" << np << " 0 " << surface_order.size() << " " << nr << "\n";
  for (int k = 0; k < np; ++k) {
    const int first = mesh.node_sets.at(point_sets[k]).front();
    os << k + 1 << " " << num(mesh.nodes(0, first)) << " " << num(mesh.nodes(1, first)) << " "
       << num(mesh.nodes(2, first)) << " 1 " << k + 1 << "\n";
  }
  for (std::size_t s = 0; s < surface_order.size(); ++s) {
    os << s + 1 << " " << box << " " << surface_order[s].size();
    for (int k : surface_order[s]) os << " " << k + 1;
    os << " 0\n";
  }
  for (int r = 0; r < nr; ++r) os << r + 1 << " " << box << " 1 " << r + 1 << " 0\n";
  os << "$EndEntities\n";
  // All nodes in one block on volume 1 (Gmsh accepts nodes classified on any entity).
  const int n = mesh.num_nodes();
  os << "$Nodes\n1 " << n << " 1 " << n << "\n3 1 0 " << n << "\n";
  for (int i = 0; i < n; ++i) os << i + 1 << "\n";
  for (int i = 0; i < n; ++i)
    os << num(mesh.nodes(0, i)) << " " << num(mesh.nodes(1, i)) << " " << num(mesh.nodes(2, i)) << "\n";
  os << "$EndNodes\n";
  long long num_elements = mesh.num_tets();
  for (const auto& [names, tris] : surfaces) num_elements += static_cast<long long>(tris.size());
  for (const auto& p : point_sets) num_elements += static_cast<long long>(mesh.node_sets.at(p).size());
  const std::size_t blocks = runs.size() + surface_order.size() + point_sets.size();
  os << "$Elements\n" << blocks << " " << num_elements << " 1 " << num_elements << "\n";
  long long tag = 1;
  for (const auto& run : runs) {
    os << "3 " << run.region + 1 << " 4 " << run.end - run.begin << "\n";
    for (int e = run.begin; e < run.end; ++e) {
      const auto& t = mesh.tets[e];
      os << tag++ << " " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << " " << t[3] + 1 << "\n";
    }
  }
  for (std::size_t s = 0; s < surface_order.size(); ++s) {
    const auto& tris = surfaces.at(surface_order[s]);
    os << "2 " << s + 1 << " 2 " << tris.size() << "\n";
    for (const auto& f : tris) os << tag++ << " " << f[0] + 1 << " " << f[1] + 1 << " " << f[2] + 1 << "\n";
  }
  for (int k = 0; k < np; ++k) {
    const auto& set = mesh.node_sets.at(point_sets[k]);
    os << "0 " << k + 1 << " 15 " << set.size() << "\n";
    for (int i : set) os << tag++ << " " << i + 1 << "\n";
  }
  os << "$EndElements\n";
  return os.str();
}

SurfaceMesh capsule_surface(const Capsule& c, int around, int per_cap) {
  if (around < 3 || per_cap < 1) throw std::invalid_argument("capsule_surface: need around >= 3 and per_cap >= 1");
  Eigen::Vector3d w = c.b - c.a;
  if (w.norm() < 1e-12) w = Eigen::Vector3d::UnitY();
  w.normalize();
  const Eigen::Vector3d u = w.unitOrthogonal(), v = w.cross(u);
  SurfaceMesh s;
  // Latitude rings from the pole beyond a to the pole beyond b.
  std::vector<std::pair<Eigen::Vector3d, double>> rings;   // centre, radius
  for (int k = 1; k <= per_cap; ++k) {
    const double phi = 0.5 * kPi * k / per_cap;   // from the pole
    rings.push_back({c.a - c.radius * std::cos(phi) * w, c.radius * std::sin(phi)});
  }
  for (int k = per_cap; k >= 1; --k) {
    const double phi = 0.5 * kPi * k / per_cap;
    rings.push_back({c.b + c.radius * std::cos(phi) * w, c.radius * std::sin(phi)});
  }
  s.points.push_back(c.a - c.radius * w);
  for (const auto& [centre, r] : rings)
    for (int j = 0; j < around; ++j) {
      const double a = 2.0 * kPi * j / around;
      s.points.push_back(centre + r * (std::cos(a) * u + std::sin(a) * v));
    }
  s.points.push_back(c.b + c.radius * w);
  const int last = static_cast<int>(s.points.size()) - 1;
  auto id = [&](int ring, int j) { return 1 + ring * around + (j % around); };
  // (u, v, w) is right-handed: going round +j and along +w, (j, j+1, next ring) faces outward.
  for (int j = 0; j < around; ++j) s.triangles.push_back({0, id(0, j + 1), id(0, j)});
  for (int ring = 0; ring + 1 < static_cast<int>(rings.size()); ++ring)
    for (int j = 0; j < around; ++j) {
      s.triangles.push_back({id(ring, j), id(ring, j + 1), id(ring + 1, j + 1)});
      s.triangles.push_back({id(ring, j), id(ring + 1, j + 1), id(ring + 1, j)});
    }
  const int lr = static_cast<int>(rings.size()) - 1;
  for (int j = 0; j < around; ++j) s.triangles.push_back({last, id(lr, j), id(lr, j + 1)});
  return s;
}

void write_bones_vtp(const std::filesystem::path& path, const ArmModel& model, double theta_rad) {
  const Eigen::Matrix3d R = axis_rotation(model.hinge_axis, theta_rad);
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<int, 3>> tris;
  std::vector<int> bone, capsule;
  int index = 0;
  auto add = [&](const Capsule& c, int which, bool moves) {
    Capsule placed = c;
    if (moves) {
      placed.a = model.hinge_point + R * (c.a - model.hinge_point);
      placed.b = model.hinge_point + R * (c.b - model.hinge_point);
    }
    const auto s = capsule_surface(placed);
    const int offset = static_cast<int>(points.size());
    points.insert(points.end(), s.points.begin(), s.points.end());
    for (auto t : s.triangles) {
      for (int& i : t) i += offset;
      tris.push_back(t);
      bone.push_back(which);
      capsule.push_back(index);
    }
    ++index;
  };
  for (const auto& c : model.humerus) add(c, 0, false);
  for (const auto& c : model.forearm) add(c, 1, true);
  std::ostringstream os;
  os << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n"
     << "<PolyData>\n<Piece NumberOfPoints=\"" << points.size() << "\" NumberOfPolys=\"" << tris.size() << "\">\n"
     << "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& p : points) os << num(p.x()) << " " << num(p.y()) << " " << num(p.z()) << "\n";
  os << "</DataArray>\n</Points>\n<Polys>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& t : tris) os << t[0] << " " << t[1] << " " << t[2] << "\n";
  os << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t k = 0; k < tris.size(); ++k) os << 3 * (k + 1) << "\n";
  os << "</DataArray>\n</Polys>\n<CellData Scalars=\"bone\">\n<DataArray type=\"Int32\" Name=\"bone\" format=\"ascii\">\n";
  for (int b : bone) os << b << "\n";
  os << "</DataArray>\n<DataArray type=\"Int32\" Name=\"capsule\" format=\"ascii\">\n";
  for (int c : capsule) os << c << "\n";
  os << "</DataArray>\n</CellData>\n</Piece>\n</PolyData>\n</VTKFile>\n";
  doe::write_file_atomic(path, os.str());
}

void write_arm_files(const ArmModel& model, const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create directory " + dir.string() + ": " + ec.message());
  const auto& mesh = model.mesh;
  if (model.tet_fibre.size() != mesh.tets.size())
    throw std::invalid_argument("write_arm_files: " + std::to_string(model.tet_fibre.size()) + " fibres for " +
                                std::to_string(mesh.tets.size()) + " tets");
  // Cell data: region, part, muscle, fibre.
  std::vector<int> part_of(mesh.region_names.size(), -1), muscle_of(mesh.region_names.size(), -1);
  for (std::size_t m = 0; m < model.muscles.size(); ++m)
    for (int p = 0; p < 5; ++p) {
      const int r = mesh.region(model.muscles[m].region(region_parts()[p]));
      part_of[r] = p;
      muscle_of[r] = static_cast<int>(m);
    }
  fe::VtuData data;
  fe::VtuArray region{"region", 1, {}, true}, part{"part", 1, {}, true}, muscle{"muscle", 1, {}, true},
      fibre{"fibre", 3, {}, false};
  for (int e = 0; e < mesh.num_tets(); ++e) {
    const int r = mesh.tet_region[e];
    region.values.push_back(r);
    part.values.push_back(part_of[r]);
    muscle.values.push_back(muscle_of[r]);
    for (int k = 0; k < 3; ++k) fibre.values.push_back(model.tet_fibre[e][k]);
  }
  data.cell_data = {region, part, muscle, fibre};
  fe::write_vtu(dir / "arm_muscles.vtu", mesh.nodes, mesh.tets, data);
  write_bones_vtp(dir / "arm_bones.vtp", model, 0.0);
  doe::write_file_atomic(dir / "arm.msh", gmsh_text(mesh));
  doe::write_file_atomic(dir / "tet_counts.txt", tet_count_table(model));
  doe::write_file_atomic(dir / "tet_counts.json", tet_count_json(model).dump(2) + "\n");
  doe::write_file_atomic(dir / "arm_model.json", model_json(model).dump(2) + "\n");
}

nlohmann::json model_json(const ArmModel& model) {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  nlohmann::json bones = nlohmann::json::array();
  for (const auto& c : model.humerus)
    bones.push_back({{"name", c.name}, {"bone", "humerus"}, {"a", vec(c.a)}, {"b", vec(c.b)}, {"radius", c.radius}});
  for (const auto& c : model.forearm)
    bones.push_back({{"name", c.name}, {"bone", "forearm"}, {"a", vec(c.a)}, {"b", vec(c.b)}, {"radius", c.radius}});
  nlohmann::json muscles = nlohmann::json::array();
  for (const auto& m : model.muscles)
    muscles.push_back({{"name", m.name}, {"key", m.key}, {"role", m.role == MuscleRole::flexor ? "flexor" : "extensor"},
                       {"tendon_prestretch", m.tendon_prestretch}, {"transition_prestretch", m.transition_prestretch}});
  const auto forearm = model.mesh.node_sets.find(model.forearm_set);
  return {{"units", "mm, t, s"},
          {"hinge_point", vec(model.hinge_point)},
          {"hinge_axis", vec(model.hinge_axis)},
          {"theta_ini_deg", model.theta_ini_deg},
          {"forearm_mass_t", model.forearm_mass_t},
          {"forearm_centre_of_mass", vec(model.forearm_centre_of_mass)},
          {"bones", bones},
          {"muscles", muscles},
          {"forearm_nodes", forearm != model.mesh.node_sets.end() ? forearm->second : std::vector<int>{}},
          {"num_nodes", model.mesh.num_nodes()},
          {"num_tets", model.mesh.num_tets()}};
}

}  // namespace prestretch::arm
