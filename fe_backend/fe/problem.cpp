#include "fe_backend/fe/problem.hpp"

#include <cmath>
#include <set>
#include <stdexcept>

namespace prestretch::fe {

const char* to_string(VolumeAveraging averaging) {
  return averaging == VolumeAveraging::nodal ? "nodal" : "patch";
}

std::optional<VolumeAveraging> parse_volume_averaging(std::string_view name) {
  if (name == "nodal") return VolumeAveraging::nodal;
  if (name == "patch") return VolumeAveraging::patch;
  return std::nullopt;
}

void validate(const Problem& problem) {
  const Mesh& mesh = problem.mesh;
  check_mesh(mesh);
  // Every region needs exactly one setup.
  std::set<std::string> seen;
  for (const RegionSetup& r : problem.regions) {
    if (!seen.insert(r.name).second)
      throw std::invalid_argument("region '" + r.name + "' is set up twice");
    mesh.region(r.name);   // throws naming the regions there are
    try {
      r.material.validate();
    } catch (const std::exception& e) {
      throw std::invalid_argument("region '" + r.name + "': " + e.what());
    }
    if (!(r.fibre.norm() > 0.0) || !r.fibre.allFinite())
      throw std::invalid_argument("region '" + r.name + "': fibre vector has zero length");
    if (!(r.density >= 0.0))
      throw std::invalid_argument("region '" + r.name + "': density must be >= 0");
  }
  for (const std::string& name : mesh.region_names)
    if (!seen.count(name))
      throw std::invalid_argument("region '" + name + "' of the mesh has no material");
  if (!problem.tet_fibre.empty()) {
    if (static_cast<int>(problem.tet_fibre.size()) != mesh.num_tets())
      throw std::invalid_argument("per-tet fibre field has " +
                                  std::to_string(problem.tet_fibre.size()) + " vectors for " +
                                  std::to_string(mesh.num_tets()) + " tets");
    for (std::size_t e = 0; e < problem.tet_fibre.size(); ++e)
      if (!(problem.tet_fibre[e].norm() > 0.0) || !problem.tet_fibre[e].allFinite())
        throw std::invalid_argument("fibre vector of tet " + std::to_string(e) +
                                    " has zero length");
  }
  std::set<int> prescribed;
  for (const DirichletCondition& d : problem.dirichlet) {
    const auto& nodes = mesh.node_set(d.node_set);
    if (!d.displacement.allFinite())
      throw std::invalid_argument("boundary condition on '" + d.node_set +
                                  "': displacement is not finite");
    for (int n : nodes) prescribed.insert(n);
  }
  for (const Traction& t : problem.tractions) {
    if (!mesh.face_sets.count(t.face_set))
      throw std::invalid_argument("traction: unknown face set '" + t.face_set + "'");
    if (!t.traction.allFinite())
      throw std::invalid_argument("traction on '" + t.face_set + "' is not finite");
  }
  if (problem.hinge) {
    const RigidHinge& h = *problem.hinge;
    for (int n : mesh.node_set(h.node_set))
      if (prescribed.count(n))
        throw std::invalid_argument("hinge: node " + std::to_string(n) + " of set '" +
                                    h.node_set + "' is also prescribed by a boundary condition");
    if (!(h.axis_direction.norm() > 0.0))
      throw std::invalid_argument("hinge: axis direction has zero length");
    if (!(h.mass >= 0.0)) throw std::invalid_argument("hinge: mass must be >= 0");
    if (!h.follow_weights.empty()) {
      if (static_cast<int>(h.follow_weights.size()) != mesh.num_nodes())
        throw std::invalid_argument("hinge: follow_weights has " + std::to_string(h.follow_weights.size()) +
                                    " entries for " + std::to_string(mesh.num_nodes()) + " nodes");
      for (std::size_t a = 0; a < h.follow_weights.size(); ++a)
        if (!(h.follow_weights[a] >= 0.0 && h.follow_weights[a] <= 1.0))
          throw std::invalid_argument("hinge: follow_weights of node " + std::to_string(a) + " is " +
                                      std::to_string(h.follow_weights[a]) + ", not in [0, 1]");
    }
  }
  for (const ContactCapsule& c : problem.contacts) {
    const std::string where = "contact capsule '" + c.name + "'";
    try {
      mesh.node_set(c.node_set);
    } catch (const std::exception& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
    if (!(c.radius > 0.0) || !c.a.allFinite() || !c.b.allFinite())
      throw std::invalid_argument(where + ": radius must be > 0 and the end points finite");
    if (!(c.stiffness >= 0.0) || !std::isfinite(c.stiffness))
      throw std::invalid_argument(where + ": stiffness must be >= 0");
  }
  for (const AnchorSpring& s : problem.springs) {
    const std::string where = "spring '" + s.name + "'";
    if (s.node < 0 || s.node >= mesh.num_nodes())
      throw std::invalid_argument(where + ": node " + std::to_string(s.node) + " is not in the mesh");
    if (!(s.stiffness >= 0.0) || !std::isfinite(s.stiffness) || !s.anchor.allFinite() ||
        !std::isfinite(s.rest_length))
      throw std::invalid_argument(where + ": stiffness must be >= 0 and the anchor finite");
  }
  for (const SurfaceContact& c : problem.surface_contacts) {
    const std::string where = "surface contact '" + c.name + "'";
    try {
      mesh.node_set(c.node_set);
      for (const std::string& r : c.master_regions) mesh.region(r);
    } catch (const std::exception& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
    if (c.master_regions.empty()) throw std::invalid_argument(where + ": no master regions");
    if (!(c.stiffness >= 0.0) || !std::isfinite(c.stiffness))
      throw std::invalid_argument(where + ": stiffness must be >= 0");
    if (!(c.search_radius > 0.0) || !std::isfinite(c.search_radius) || !(c.max_depth > 0.0) ||
        !std::isfinite(c.max_depth))
      throw std::invalid_argument(where + ": search_radius and max_depth must be > 0");
    if (!(c.smoothing >= 0.0) || !(c.smoothing < c.max_depth))
      throw std::invalid_argument(where + ": smoothing must be >= 0 and below max_depth");
  }
  if (problem.steps.empty()) throw std::invalid_argument("problem has no load steps");
  for (std::size_t s = 0; s < problem.steps.size(); ++s) {
    const LoadStep& step = problem.steps[s];
    const std::string where = "step " + std::to_string(s + 1) +
                              (step.name.empty() ? "" : " ('" + step.name + "')");
    if (step.increments < 1) throw std::invalid_argument(where + ": increments must be >= 1");
    if (step.hinge_moment && step.hinge_angle)
      throw std::invalid_argument(where + ": give either a hinge moment or a hinge angle");
    if ((step.hinge_moment || step.hinge_angle) && !problem.hinge)
      throw std::invalid_argument(where + ": hinge target but the problem has no hinge");
    for (const auto& [name, load] : step.fibre) {
      try {
        mesh.region(name);
      } catch (const std::exception& e) {
        throw std::invalid_argument(where + ": " + e.what());
      }
      if (!(load.activation >= 0.0 && load.activation <= 1.0))
        throw std::invalid_argument(where + ": activation of '" + name + "' must be in [0, 1]");
      if (!std::isfinite(load.prestretch))
        throw std::invalid_argument(where + ": pre-stretch of '" + name + "' is not finite");
    }
  }
}

}  // namespace prestretch::fe
