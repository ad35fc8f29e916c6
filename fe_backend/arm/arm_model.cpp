#include "fe_backend/arm/arm_model.hpp"

#include <algorithm>
#include <stdexcept>

#include "fe_backend/arm/geometry.hpp"
#include "fe_backend/fe/laplace.hpp"

namespace prestretch::arm {

MeshLevel parse_mesh_level(std::string_view text) {
  if (text == "coarse") return MeshLevel::coarse;
  if (text == "medium") return MeshLevel::medium;
  if (text == "fine") return MeshLevel::fine;
  throw std::invalid_argument("unknown mesh level '" + std::string(text) + "' (expected coarse|medium|fine)");
}

std::string to_string(MeshLevel level) {
  switch (level) {
    case MeshLevel::coarse: return "coarse";
    case MeshLevel::medium: return "medium";
    case MeshLevel::fine: return "fine";
  }
  return "coarse";
}

namespace {

// Everything of the model but the mesh and the fibres: the synthetic bones, hinge and muscle
// data (a user's mesh is taken to be in the same frame and pose).
ArmModel model_frame(const ArmGeometry& g) {
  ArmModel model;
  for (const auto& spec : g.muscles)
    model.muscles.push_back({spec.name, spec.key, spec.role, spec.tendon_prestretch, spec.transition_prestretch});
  model.humerus = g.humerus;
  model.forearm = g.forearm;
  model.hinge_point = g.hinge_point;
  model.hinge_axis = g.hinge_axis;
  model.theta_ini_deg = g.theta_ini_deg;
  model.forearm_mass_t = g.forearm_mass_t;
  model.forearm_centre_of_mass = g.forearm_centre_of_mass;
  return model;
}

// Fibre field per muscle (Handsfield et al. 2017): u = 0 on the origin face, u = 1 on the
// insertion face, fibre = ∇u/|∇u| in each tet of the muscle's five regions.
void compute_fibres(ArmModel& model) {
  const fe::Mesh& mesh = model.mesh;
  model.tet_fibre.assign(mesh.tets.size(), Eigen::Vector3d::Zero());
  std::vector<int> owner(mesh.region_names.size(), -1);
  for (std::size_t m = 0; m < model.muscles.size(); ++m)
    for (const auto& part : region_parts()) owner[mesh.region(model.muscles[m].region(part))] = static_cast<int>(m);
  for (std::size_t m = 0; m < model.muscles.size(); ++m) {
    const auto& muscle = model.muscles[m];
    std::vector<int> ids;
    std::vector<std::array<int, 4>> tets;
    for (int e = 0; e < mesh.num_tets(); ++e)
      if (owner[mesh.tet_region[e]] == static_cast<int>(m)) {
        ids.push_back(e);
        tets.push_back(mesh.tets[e]);
      }
    try {
      const auto result = fe::solve_laplace(mesh.nodes, tets, mesh.node_set(muscle.origin_set()),
                                            mesh.node_set(muscle.insertion_set()));
      for (std::size_t k = 0; k < ids.size(); ++k) model.tet_fibre[ids[k]] = result.direction[k];
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("fibres of " + muscle.name + ": " + e.what());
    }
  }
  for (int e = 0; e < mesh.num_tets(); ++e)
    if (owner[mesh.tet_region[e]] < 0)
      throw std::invalid_argument("tet " + std::to_string(e) + " is in region '" + mesh.region_names[mesh.tet_region[e]] +
                                  "', which belongs to no muscle");
}

std::vector<int> set_union(const fe::Mesh& mesh, const std::vector<std::string>& names) {
  std::vector<int> out;
  for (const auto& n : names) {
    const auto& s = mesh.node_set(n);
    out.insert(out.end(), s.begin(), s.end());
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void attachment_sets(ArmModel& model) {
  std::vector<std::string> origins, insertions;
  for (const auto& m : model.muscles) {
    origins.push_back(m.origin_set());
    insertions.push_back(m.insertion_set());
  }
  auto& mesh = model.mesh;
  if (!mesh.node_sets.count(model.humerus_set)) mesh.node_sets[model.humerus_set] = set_union(mesh, origins);
  if (!mesh.node_sets.count(model.forearm_set)) mesh.node_sets[model.forearm_set] = set_union(mesh, insertions);
  // Matching face sets (so the .msh carries them as surfaces), when the muscles have them.
  auto faces = [&](const std::string& name, const std::vector<std::string>& parts) {
    if (mesh.face_sets.count(name)) return;
    std::vector<std::array<int, 3>> all;
    for (const auto& p : parts) {
      const auto it = mesh.face_sets.find(p);
      if (it == mesh.face_sets.end()) return;
      all.insert(all.end(), it->second.begin(), it->second.end());
    }
    mesh.face_sets[name] = all;
  };
  faces(model.humerus_set, origins);
  faces(model.forearm_set, insertions);
}

}  // namespace

ArmModel build_arm(const ArmOptions& options) {
  const ArmGeometry g = ArmGeometry::standard();
  ArmModel model = model_frame(g);
  fe::Mesh& mesh = model.mesh;
  std::vector<fe::Mesh> parts;
  int nodes = 0;
  for (const auto& spec : g.muscles) {
    TubeResolution resolution = tube_resolution(spec.name, options.level);
    resolution.exact_area = options.exact_sections;
    parts.push_back(mesh_tube(Tube(spec), resolution));
    nodes += parts.back().num_nodes();
  }
  mesh.nodes.resize(3, nodes);
  int node_offset = 0;
  for (const auto& part : parts) {
    const int region_offset = static_cast<int>(mesh.region_names.size());
    mesh.nodes.middleCols(node_offset, part.num_nodes()) = part.nodes;
    for (std::size_t e = 0; e < part.tets.size(); ++e) {
      auto t = part.tets[e];
      for (int& i : t) i += node_offset;
      mesh.tets.push_back(t);
      mesh.tet_region.push_back(part.tet_region[e] + region_offset);
    }
    mesh.region_names.insert(mesh.region_names.end(), part.region_names.begin(), part.region_names.end());
    for (const auto& [name, set] : part.node_sets) {
      auto& out = mesh.node_sets[name];
      for (int i : set) out.push_back(i + node_offset);
    }
    for (const auto& [name, set] : part.face_sets) {
      auto& out = mesh.face_sets[name];
      for (auto f : set) {
        for (int& i : f) i += node_offset;
        out.push_back(f);
      }
    }
    node_offset += part.num_nodes();
  }
  attachment_sets(model);
  fe::check_mesh(mesh);
  compute_fibres(model);
  return model;
}

ArmModel read_arm(const std::filesystem::path& msh_path) {
  fe::Mesh mesh = fe::read_gmsh(msh_path);
  ArmModel model = model_frame(ArmGeometry::standard());
  const std::string file = msh_path.string();
  // Every required group, in a fixed order, before anything is computed.
  for (const auto& m : model.muscles) {
    for (const auto& part : region_parts()) {
      const std::string name = m.region(part);
      if (std::find(mesh.region_names.begin(), mesh.region_names.end(), name) == mesh.region_names.end())
        throw std::invalid_argument(file + ": missing volume physical group '" + name + "' (region of " + m.name + ")");
    }
    for (const std::string& name : {m.origin_set(), m.insertion_set()}) {
      const auto it = mesh.node_sets.find(name);
      if (it == mesh.node_sets.end() || it->second.empty())
        throw std::invalid_argument(file + ": missing physical group '" + name + "' (attachment node set of " + m.name + ")");
    }
  }
  model.mesh = std::move(mesh);
  try {
    attachment_sets(model);
    compute_fibres(model);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(file + ": " + e.what());
  }
  return model;
}

}  // namespace prestretch::arm
