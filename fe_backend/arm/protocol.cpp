#include "fe_backend/arm/protocol.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>

#include "fe_backend/arm/geometry.hpp"
#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/cholmod_solver.hpp"
#include "fe_backend/fe/contact.hpp"
#include "fe_backend/fe/surface_contact.hpp"
#include "fe_backend/fe/forces.hpp"
#include "fe_backend/fe/output_fields.hpp"
#include "fe_backend/fe/transfer.hpp"
#include "fe_backend/fe/vtu.hpp"

namespace prestretch::arm {

namespace {

constexpr double kPi = 3.14159265358979323846;
double rad(double deg) { return deg * kPi / 180.0; }
double deg(double r) { return r * 180.0 / kPi; }

using Clock = std::chrono::steady_clock;

const char* const kParts[] = {"belly", "transition_proximal", "transition_distal", "tendon_proximal",
                              "tendon_distal"};

// Nodes on the boundary of the mesh (faces that belong to one tet only).
std::vector<char> boundary_nodes(const fe::Mesh& mesh) {
  std::vector<char> on(mesh.num_nodes(), 0);
  for (const auto& f : fe::boundary_faces(mesh.nodes, mesh.tets))
    for (int a : f) on[a] = 1;
  return on;
}

Eigen::Vector3d centroid(const fe::Mesh& mesh, const std::vector<int>& nodes) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int a : nodes) c += mesh.nodes.col(a);
  return nodes.empty() ? c : Eigen::Vector3d(c / static_cast<double>(nodes.size()));
}

// Muscle m's nodes, ascending: those of the tets of its regions ("<muscle>.<part>").
std::vector<int> muscle_nodes(const fe::Mesh& mesh, const MusclePart& m) {
  std::vector<char> mine(mesh.num_nodes(), 0);
  for (int e = 0; e < mesh.num_tets(); ++e)
    if (mesh.region_names[mesh.tet_region[e]].rfind(m.name + ".", 0) == 0)
      for (int a : mesh.tets[e]) mine[a] = 1;
  std::vector<int> nodes;
  for (int a = 0; a < mesh.num_nodes(); ++a)
    if (mine[a]) nodes.push_back(a);
  return nodes;
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

}  // namespace

fe::SolverOptions arm_solver_options() {
  fe::SolverOptions o;
  // Absolute test only. The relative one is measured against the residual where an increment
  // starts; in LS-2 that is the jump of the forearm-carried nodes into the stiff distal tendons
  // (C4 = 25). At a corner of the box (an .05 bi .45 ba .45 br .45 tr .05, docs/arm.md) 1e-6 of
  // it let LS-2 end about 2e6 N out of balance, with a brachioradialis tendon layer stretched to
  // λ = 1.84 carrying 2.8e7 N. The forces here are at most a few hundred N, so 20 mN is also
  // about 1e-4 of the largest of them.
  o.residual_tolerance = 0.0;
  o.absolute_residual_tolerance = 2e-2;
  o.max_newton_iterations = 15;
  o.min_increment = 1.0 / 64.0;
  // The arm's Newton paths take fewer iterations when the two tangents after an indefinite one
  // are factored shifted straight away: 922 against 1,206 at the paper's optimum on the coarse
  // mesh (docs/arm.md), where the FE core's spindle is faster trying each tangent plain.
  o.shifted_after_indefinite = 2;
  // No divergence test: on the arm the full Newton attempts it ends would have converged. At the
  // paper's optimum on the coarse mesh it raised LS-6 from 172 to 499 Newton iterations (8
  // increments cut back instead of 1), 1,239 against 934 for the design point (docs/arm.md).
  o.divergence_factor = 0.0;
  // Free-hinge increments turn the forearm by at most about 1.5° each (after the first of a
  // solve). Over the 16-point robustness sample: 13,201 → 12,928 Newton iterations, LS-3
  // 3,491 → 3,174 and 72 → 56 cut-backs in all, every point converged; at the paper's optimum
  // 834 → 515 (docs/arm.md). 1.5° was the only budget measured over the sample.
  o.max_turn_per_increment = 1.5 * M_PI / 180.0;
  // A crawling pseudo-transient solve is given up after 4 falling iterations instead of the FE
  // core's 10. Over the 16-point robustness sample: 12,928 → 12,622 Newton iterations, r the same
  // to 4 digits at every point and no point slower (6: 12,708); medium at the paper's optimum
  // 1,568 → 1,389 (docs/arm.md).
  o.crawl_window = 4;
  // No retry from the last equilibrium after a failed start from the secant: the arm's
  // measurements were made without it, and at the paper's optimum it took 643 Newton iterations
  // against 636 (backend option `retry-from-last` turns it on; docs/fe.md §4).
  o.retry_from_last_equilibrium = false;
  // Indefinite tangents factored in one pass with their few non-positive pivots replaced
  // (docs/fe.md §3): with following frames 65 % of the tangents at the paper's optimum are
  // indefinite (120 mm), and this took its CPU time from 51.1 to 34.8 s; over the 16-point
  // sample 60 mm with it took 626 s, 120 mm without it 710 s, side by side on one core each
  // (docs/arm.md "Following frames").
  o.regularize_pivots = true;
  // Newton steps that overshoot the energy's minimum along their line by far are scaled back to
  // it (fe::SolverOptions::energy_line_search): a slack muscle (the brachioradialis carries
  // 0.1-0.5 N in LS-1 and LS-2 at the paper's optimum) sways by a millimetre per step, back and
  // forth. At the paper's optimum 525 Newton iterations against 669; over the 16-point sample
  // 10,233 against 11,114, every point at its first attempt and r the same to 0.0002. η = 1, or
  // searching only where the full step also raised ‖R‖∞, took fewer, but point 13 then needed
  // the retry (docs/arm.md "The energy line search").
  o.energy_line_search = 0.25;
  // An increment whose Newton solve fails after it passed within twice the tolerance ends at its
  // best iterate (fe::SolverOptions::stall_acceptance): over the 16-point sample 7,779 Newton
  // iterations against 8,066, r the same to 0.0001 at every point; it acted at 2 of them and
  // at the paper's optimum, where it took 431 against 425 (docs/arm.md "Accepted at the stall").
  o.stall_acceptance = 2.0;
  // The hinge's moment residual weighed as its force at 10 mm (fe::SolverOptions::moment_lever),
  // less than any muscle's moment arm about the elbow (the anconeus' 14.8 mm is the smallest,
  // docs/arm_geometry.md), so the moment test stays at least as strict as the force test at the
  // insertions. At 1 mm Newton went on for the moment alone at the end of many increments. Over
  // the 16-point sample 6,593 Newton iterations against 7,779, no point slower, r the same to 4
  // digits and the angles to 0.003°; at the paper's optimum 385 against 431 (docs/arm.md "The
  // moment weighed at a lever").
  o.moment_lever = 10.0;
  // One thread per design point: a study runs as many design points at once as there are cores.
  o.assembly_threads = 1;
  return o;
}

nlohmann::json StepRecord::to_json() const {
  nlohmann::json j{{"name", name},
                   {"converged", converged},
                   {"theta", theta_deg},
                   {"hinge_moment_Nmm", hinge_moment_Nmm},
                   {"force_N", force_N},
                   {"newton_iterations", newton_iterations},
                   {"increments", increments},
                   {"failed_increments", failed_increments},
                   {"max_penetration_mm", max_penetration_mm},
                   {"angle_solves", angle_solves},
                   {"wall_seconds", wall_seconds},
                   {"assembly_seconds", assembly_seconds},
                   {"factorization_seconds", factorization_seconds},
                   {"solve_seconds", solve_seconds},
                   {"factorizations", factorizations},
                   {"shifted_factorizations", shifted_factorizations},
                   {"minres_iterations", minres_iterations}};
  if (!deepest_contact.empty()) j["deepest_contact"] = deepest_contact;
  j["max_muscle_penetration_mm"] = max_muscle_penetration_mm;
  j["muscle_nodes_in_contact"] = muscle_nodes_in_contact;
  if (!deepest_muscle_contact.empty()) j["deepest_muscle_contact"] = deepest_muscle_contact;
  if (!started_from.empty()) j["started_from"] = started_from;
  if (!message.empty()) j["message"] = message;
  return j;
}

nlohmann::json ProtocolSummary::to_json() const {
  nlohmann::json j{{"converged", converged}, {"theta_ini", theta_ini}, {"theta_ls1", theta_ls1},
                   {"M_E", elbow_moment_Nmm},             {"theta_ls3", theta_ls3}, {"theta_ex", theta_ex},
                   {"theta_fl", theta_fl},   {"flexion", flexion},     {"extension", extension},
                   {"rom", rom},             {"r", r},                 {"wall_seconds", wall_seconds},
                   {"num_nodes", num_nodes}, {"num_tets", num_tets},   {"num_equations", num_equations},
                   {"blas_kernels", fe::blas_kernels()}};
  j["steps"] = nlohmann::json::array();
  for (const StepRecord& s : steps) j["steps"].push_back(s.to_json());
  if (!first_attempt_failure.empty()) {
    j["first_attempt_failure"] = first_attempt_failure;
    j["retried"] = retried;
  }
  if (coarse.used) {
    j["sequenced_from"] = {{"converged", coarse.converged}, {"num_tets", coarse.num_tets},
                           {"newton_iterations", coarse.newton_iterations}, {"wall_seconds", coarse.wall_seconds}};
    if (coarse.converged) {
      j["sequenced_from"]["theta_ex"] = coarse.theta_ex;
      j["sequenced_from"]["theta_fl"] = coarse.theta_fl;
      j["sequenced_from"]["r"] = coarse.r;
    } else {
      j["sequenced_from"]["message"] = coarse.message;
    }
  }
  if (!converged) {
    j["failed_step"] = failed_step;
    j["message"] = message;
  }
  return j;
}

int ProtocolSummary::newton_iterations() const {
  int sum = 0;
  for (const StepRecord& s : steps) sum += s.newton_iterations;
  return sum;
}

std::string ProtocolSummary::report() const {
  std::ostringstream os;
  char line[320];
  std::snprintf(line, sizeof line, "arm: %d nodes, %d tets, %d equations\n", num_nodes, num_tets,
                num_equations);
  os << line;
  os << "step                  conv  Θ deg     moment Nmm  newton incr cut  pen mm   wall s  forces N\n";
  for (const StepRecord& s : steps) {
    std::snprintf(line, sizeof line, "%-21s %-5s %8.3f %12.2f %6d %4d %3d %7.4f %8.2f ",
                  s.name.substr(0, 21).c_str(), s.converged ? "yes" : "NO", s.theta_deg,
                  s.hinge_moment_Nmm, s.newton_iterations, s.increments, s.failed_increments,
                  s.max_penetration_mm, s.wall_seconds);
    os << line;
    for (const auto& [k, f] : s.force_N) os << " " << k << "=" << fmt("%.2f", f);
    os << "\n";
    if (!s.started_from.empty()) os << "  started from: " << s.started_from << "\n";
    if (!s.message.empty()) os << "  " << s.message << "\n";
  }
  if (coarse.used) {
    if (coarse.converged)
      std::snprintf(line, sizeof line,
                    "mesh sequencing: the coarse mesh (%d tets) in %.2f s, %d Newton iterations: Θ_Ex %.2f  Θ_Fl %.2f  r %.4f\n",
                    coarse.num_tets, coarse.wall_seconds, coarse.newton_iterations, coarse.theta_ex,
                    coarse.theta_fl, coarse.r);
    else
      std::snprintf(line, sizeof line, "mesh sequencing: the coarse mesh failed (%.2f s; %s): every step followed its path\n",
                    coarse.wall_seconds, coarse.message.substr(0, 200).c_str());
    os << line;
  }
  if (!first_attempt_failure.empty())
    os << "retried " << retried << "; the first attempt failed: " << first_attempt_failure << "\n";
  if (converged) {
    std::snprintf(line, sizeof line,
                  "Θ_ini %.2f  Θ_ls1 %.2f  M_E %.1f N·mm  Θ_ls3 %.2f  Θ_Ex %.2f  Θ_Fl %.2f\n"
                  "flexion %.2f°  extension %.2f°  RoM %.2f°  r %.4f  (%.2f s)\n",
                  theta_ini, theta_ls1, elbow_moment_Nmm, theta_ls3, theta_ex, theta_fl, flexion, extension, rom, r,
                  wall_seconds);
    os << line;
  } else {
    os << "FAILED in " << failed_step << ": " << message << "\n";
  }
  return os.str();
}

fe_backend::NamedValues ProtocolSummary::responses() const {
  fe_backend::NamedValues out{{"theta_ls1", theta_ls1}, {"M_E", elbow_moment_Nmm},         {"theta_ls3", theta_ls3},
                              {"theta_ex", theta_ex},   {"theta_fl", theta_fl}, {"flexion", flexion},
                              {"extension", extension}, {"rom", rom},           {"r", r}};
  for (const StepRecord& s : steps) {
    const char* tag = s.name.rfind("LS-4", 0) == 0 ? "_ls4" : s.name.rfind("LS-6", 0) == 0 ? "_ls6" : nullptr;
    if (!tag) continue;
    for (const auto& [key, f] : s.force_N) out["F_" + key + tag] = f;
  }
  return out;
}

Prestretch parse_prestretch(const std::string& text) {
  Prestretch out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size())
      throw std::invalid_argument("--prestretch: '" + item + "' is not KEY=VALUE (e.g. bi=0.15)");
    const std::string key = item.substr(0, eq), value = item.substr(eq + 1);
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(value, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != value.size() || !std::isfinite(v))
      throw std::invalid_argument("--prestretch: value '" + value + "' of '" + key + "' is not a number");
    if (!out.emplace(key, v).second)
      throw std::invalid_argument("--prestretch: '" + key + "' is given twice");
  }
  if (out.empty()) throw std::invalid_argument("--prestretch: no values given");
  return out;
}

void validate_prestretch(const ArmModel& model, const Prestretch& prestretch,
                         const ProtocolOptions& options) {
  std::string keys;
  for (const MusclePart& m : model.muscles) keys += (keys.empty() ? "" : ", ") + m.key;
  for (const auto& [key, value] : prestretch) {
    const bool known = std::any_of(model.muscles.begin(), model.muscles.end(),
                                   [&](const MusclePart& m) { return m.key == key; });
    if (!known)
      throw std::invalid_argument("pre-stretch for unknown muscle '" + key + "' (the model has " + keys + ")");
    if (!(value >= options.lower_bound && value <= options.upper_bound))
      throw std::invalid_argument("pre-stretch " + key + "=" + fmt("%g", value) + " is outside [" +
                                  fmt("%g", options.lower_bound) + ", " + fmt("%g", options.upper_bound) +
                                  "] (paper Table 5)");
  }
  for (const MusclePart& m : model.muscles)
    if (!prestretch.count(m.key))
      throw std::invalid_argument("no pre-stretch given for muscle '" + m.key + "' (" + m.name + ")");
}

std::map<std::string, fe::FibreLoad> muscle_loads(const MusclePart& m, double belly, double activation) {
  std::map<std::string, fe::FibreLoad> out;
  out[m.region("belly")] = {belly, activation};
  out[m.region("transition_proximal")] = {m.transition_prestretch, activation};
  out[m.region("transition_distal")] = {m.transition_prestretch, activation};
  out[m.region("tendon_proximal")] = {m.tendon_prestretch, activation};
  out[m.region("tendon_distal")] = {m.tendon_prestretch, activation};
  return out;
}

fe::Problem arm_problem(const ArmModel& model, const ProtocolOptions& options) {
  fe::Problem p;
  p.mesh = model.mesh;
  p.volume_averaging = options.volume_averaging;
  const fe::Mesh& mesh = p.mesh;
  // Materials per region (paper Table 2): belly muscle, transition zone, tendon.
  std::set<std::string> expected;
  for (const MusclePart& m : model.muscles)
    for (const char* part : kParts) {
      const std::string name = m.region(part);
      expected.insert(name);
      if (std::find(mesh.region_names.begin(), mesh.region_names.end(), name) == mesh.region_names.end())
        throw std::invalid_argument("arm mesh lacks the region '" + name + "'");
      fe::RegionSetup r;
      r.name = name;
      const std::string sp = part;
      r.material = sp == "belly" ? fe::MaterialParameters::muscle()
                   : sp.rfind("transition", 0) == 0 ? fe::MaterialParameters::transition()
                                                    : fe::MaterialParameters::tendon();
      r.material.fibre_frame = options.fibre_frame;
      p.regions.push_back(r);
    }
  for (const std::string& name : mesh.region_names)
    if (!expected.count(name))
      throw std::invalid_argument("arm mesh region '" + name + "' belongs to no muscle part");
  if (!model.tet_fibre.empty()) p.tet_fibre = model.tet_fibre;
  for (const std::string& set : {model.humerus_set, model.forearm_set})
    if (!mesh.node_sets.count(set)) throw std::invalid_argument("arm mesh lacks the node set '" + set + "'");
  p.dirichlet.push_back({model.humerus_set, {true, true, true}, Eigen::Vector3d::Zero()});
  fe::RigidHinge h;
  h.node_set = model.forearm_set;
  h.axis_point = model.hinge_point;
  h.axis_direction = model.hinge_axis;
  h.mass = model.forearm_mass_t;
  h.centre_of_mass = model.forearm_centre_of_mass;
  // The elbow stops (in the moment balance of moment-mode solves; the angle search adds them
  // itself through stop_moment).
  h.angle_min = rad(options.theta_min_deg - model.theta_ini_deg);
  h.angle_max = rad(options.theta_max_deg - model.theta_ini_deg);
  h.stop_stiffness = options.stop_stiffness_Nmm_per_rad;
  h.follow_length = options.follow_length_mm;
  if (options.follow_past_elbow_mm > 0.0) {
    h.follow_weights.assign(mesh.num_nodes(), 0.0);
    for (const MusclePart& m : model.muscles) {
      const Eigen::Vector3d o = centroid(mesh, mesh.node_set(m.origin_set()));
      const Eigen::Vector3d line = centroid(mesh, mesh.node_set(m.insertion_set())) - o;
      const Eigen::Vector3d along = line.normalized();
      // Where the origin-insertion line passes the elbow: its point nearest the hinge's axis
      // point, as a distance along it.
      const double elbow = (model.hinge_point - o).dot(along);
      for (int a : muscle_nodes(mesh, m)) {
        const double beyond = (mesh.nodes.col(a) - o).dot(along) - elbow;
        h.follow_weights[a] = std::clamp(beyond / options.follow_past_elbow_mm, 0.0, 1.0);
      }
    }
  }
  p.hinge = h;

  // Contact candidates: boundary nodes that are neither tied to a bone nor already inside the
  // capsule in the reference pose (those lie where the geometry attaches muscle to bone).
  const std::vector<char> surface = boundary_nodes(mesh);
  std::vector<char> tied(mesh.num_nodes(), 0);
  for (const std::string& set : {model.humerus_set, model.forearm_set})
    for (int a : mesh.node_set(set)) tied[a] = 1;
  struct Bone { const Capsule* capsule; bool moves; };
  std::vector<Bone> bones;
  for (const Capsule& c : model.humerus) bones.push_back({&c, false});
  for (const Capsule& c : model.forearm) bones.push_back({&c, true});
  if (options.contact)
    for (const Bone& b : bones) {
      std::vector<int> candidates;
      for (int a = 0; a < mesh.num_nodes(); ++a) {
        if (!surface[a] || tied[a]) continue;
        const Eigen::Vector3d X = mesh.nodes.col(a);
        const double d = (X - fe::closest_point_on_segment(b.capsule->a, b.capsule->b, X)).norm();
        // Nodes within a few radii only: far nodes cannot reach the bone in one design point.
        if (d >= b.capsule->radius && d < b.capsule->radius + 60.0) candidates.push_back(a);
      }
      const std::string set = "contact." + b.capsule->name;
      p.mesh.node_sets[set] = candidates;
      p.contacts.push_back({b.capsule->name, b.capsule->a, b.capsule->b, b.capsule->radius, b.moves, set,
                            options.contact_stiffness, options.contact_smoothing});
    }

  // Muscle on muscle: the free surface nodes of muscle A against the boundary of muscle B.
  if (options.muscle_contact) {
    std::vector<int> region_owner(mesh.region_names.size(), -1), owner(mesh.num_nodes(), -1);
    for (std::size_t m = 0; m < model.muscles.size(); ++m)
      for (const auto& part : region_parts()) region_owner[mesh.region(model.muscles[m].region(part))] = static_cast<int>(m);
    for (int e = 0; e < mesh.num_tets(); ++e)
      for (int a : mesh.tets[e]) owner[a] = region_owner[mesh.tet_region[e]];
    for (std::size_t A = 0; A < model.muscles.size(); ++A) {
      std::vector<int> slaves;
      for (int a = 0; a < mesh.num_nodes(); ++a)
        if (surface[a] && !tied[a] && owner[a] == static_cast<int>(A)) slaves.push_back(a);
      const std::string set = "contact." + model.muscles[A].name;
      p.mesh.node_sets[set] = slaves;
      for (std::size_t B = 0; B < model.muscles.size(); ++B) {
        if (B == A) continue;
        fe::SurfaceContact c;
        c.name = model.muscles[A].name + "/" + model.muscles[B].name;
        c.node_set = set;
        for (const auto& part : region_parts()) c.master_regions.push_back(model.muscles[B].region(part));
        c.stiffness = options.muscle_contact_stiffness > 0.0 ? options.muscle_contact_stiffness : options.contact_stiffness;
        c.search_radius = options.muscle_contact_search_mm;
        c.max_depth = options.muscle_contact_max_depth_mm;
        c.smoothing = options.contact_smoothing;
        c.exact_tangent = options.exact_contact_tangent;
        p.surface_contacts.push_back(c);
      }
    }
  }

  // Bands over biceps and brachioradialis (paper Fig. 1): springs from mid-belly surface nodes to
  // the nearest bone axis point, each k = E A / (L n) so the band's stiffness E A / L is shared.
  if (options.bands && !bones.empty())
    for (const MusclePart& m : model.muscles) {
      if (m.name != "biceps" && m.name != "brachioradialis") continue;
      const Eigen::Vector3d o = centroid(mesh, mesh.node_set(m.origin_set()));
      const Eigen::Vector3d i = centroid(mesh, mesh.node_set(m.insertion_set()));
      const Eigen::Vector3d axis = i - o;
      const int belly = mesh.region(m.region("belly"));
      std::vector<char> in_belly(mesh.num_nodes(), 0);
      for (int e = 0; e < mesh.num_tets(); ++e)
        if (mesh.tet_region[e] == belly)
          for (int a : mesh.tets[e]) in_belly[a] = 1;
      std::vector<std::pair<double, int>> ranked;
      for (int a = 0; a < mesh.num_nodes(); ++a)
        if (in_belly[a] && surface[a] && !tied[a])
          ranked.push_back({std::abs((mesh.nodes.col(a) - o).dot(axis) / axis.squaredNorm() - 0.5), a});
      std::sort(ranked.begin(), ranked.end());
      const int n = std::min<int>(options.band_nodes, static_cast<int>(ranked.size()));
      for (int q = 0; q < n; ++q) {
        const int a = ranked[q].second;
        const Eigen::Vector3d X = mesh.nodes.col(a);
        const Bone* best = nullptr;
        double best_gap = 1e300;
        Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
        for (const Bone& b : bones) {
          const Eigen::Vector3d c = fe::closest_point_on_segment(b.capsule->a, b.capsule->b, X);
          const double gap = (X - c).norm() - b.capsule->radius;
          if (gap < best_gap) {
            best_gap = gap;
            best = &b;
            anchor = c;
          }
        }
        const double L = std::max((X - anchor).norm(), 1.0);
        const double k = options.band_modulus * options.band_width * options.band_thickness / (L * n);
        p.springs.push_back({m.name + ".band", a, anchor, best->moves, k, -1.0});
      }
    }
  return p;
}

struct ArmSimulation::Impl {
  fe::Problem problem;
  fe::State state;
  // Share of a hinge rotation each node follows in the predictor (0 at the origin, 1 at the
  // insertion, linear along the muscle's origin-insertion axis).
  std::vector<double> follow;
  std::vector<int> muscle_of;   // per node, -1 for none
  std::unique_ptr<fe::Assembler> assembler;   // for forces and VTU output
  std::unique_ptr<fe::VtuSeries> series;
  std::string series_dir;
  std::map<std::string, double> activation;   // per muscle key, at the end of the last step
};

ArmSimulation::ArmSimulation(const ArmModel& model, const Prestretch& prestretch,
                             const ProtocolOptions& options)
    : model_(model), prestretch_(prestretch), options_(options), impl_(new Impl) {
  try {
    validate_prestretch(model, prestretch, options);
    impl_->problem = arm_problem(model, options);
    impl_->problem.steps = {fe::LoadStep{}};
    impl_->assembler = std::make_unique<fe::Assembler>(impl_->problem);
    const fe::Mesh& mesh = impl_->problem.mesh;
    impl_->follow.assign(mesh.num_nodes(), 0.0);
    impl_->muscle_of.assign(mesh.num_nodes(), -1);
    for (std::size_t mi = 0; mi < model.muscles.size(); ++mi) {
      const MusclePart& m = model.muscles[mi];
      const Eigen::Vector3d o = centroid(mesh, mesh.node_set(m.origin_set()));
      const Eigen::Vector3d axis = centroid(mesh, mesh.node_set(m.insertion_set())) - o;
      for (int a : muscle_nodes(mesh, m)) {
        impl_->follow[a] = std::clamp((mesh.nodes.col(a) - o).dot(axis) / axis.squaredNorm(), 0.0, 1.0);
        impl_->muscle_of[a] = static_cast<int>(mi);
      }
    }
  } catch (...) {
    delete impl_;
    throw;
  }
}

ArmSimulation::~ArmSimulation() { delete impl_; }

ArmSimulation::Checkpoint ArmSimulation::checkpoint() const {
  return {impl_->state, impl_->activation};
}

void ArmSimulation::restore(const Checkpoint& c) {
  impl_->state = c.state;
  impl_->activation = c.activation;
}

double ArmSimulation::theta_deg() const { return model_.theta_ini_deg + deg(impl_->state.hinge_angle); }
int ArmSimulation::num_equations() const { return impl_->assembler->num_equations(); }
const fe::State& ArmSimulation::state() const { return impl_->state; }
const fe::Problem& ArmSimulation::problem() const { return impl_->problem; }

StepRecord ArmSimulation::run(fe::LoadStep step) {
  const auto t0 = Clock::now();
  StepRecord rec;
  rec.name = step.name;
  fe::Problem& p = impl_->problem;
  step.increments = std::max(1, step.increments);
  p.steps = {step};
  fe::SolverOptions so = options_.solver;
  fe::Penetration worst;
  const fe::SurfaceContactMasters contact_masters = fe::surface_contact_masters(p);
  so.after_increment = [&](const fe::State& s, int, int) {
    const Eigen::Matrix3Xd x = p.mesh.nodes + s.displacement;
    if (!p.contacts.empty()) {
      const fe::Penetration pen = fe::max_penetration(p, x, s.hinge_angle);
      if (pen.depth > worst.depth) worst = pen;
    }
    const fe::SurfacePenetration muscle = fe::max_surface_penetration(p, contact_masters, x);
    if (muscle.depth > rec.max_muscle_penetration_mm) {
      rec.max_muscle_penetration_mm = muscle.depth;
      rec.deepest_muscle_contact = muscle.contact;
    }
    rec.muscle_nodes_in_contact = std::max(rec.muscle_nodes_in_contact, muscle.nodes_in_contact);
    if (muscle.depth > worst.depth) {
      worst.depth = muscle.depth;
      worst.capsule = muscle.contact;
    }
  };
  so.after_step = nullptr;
  const fe::SolveSummary summary = fe::solve(p, so, &impl_->state);
  const fe::StepSummary& s = summary.steps.at(0);
  rec.converged = s.converged;
  rec.newton_iterations = s.newton_iterations;
  rec.assembly_seconds = s.assembly_seconds;
  rec.factorization_seconds = s.factorization_seconds;
  rec.solve_seconds = s.solve_seconds;
  rec.factorizations = s.factorizations;
  rec.shifted_factorizations = s.fallback_factorizations;
  rec.minres_iterations = s.minres_iterations;
  rec.increments = s.increments;
  rec.failed_increments = s.failed_increments;
  rec.message = s.message;
  rec.theta_deg = theta_deg();
  rec.hinge_moment_Nmm = impl_->state.hinge_moment;
  rec.max_penetration_mm = worst.depth;
  rec.deepest_contact = worst.capsule;
  if (impl_->state.initialized) {
    std::vector<std::string> sets;
    for (const MusclePart& m : model_.muscles) sets.push_back(m.insertion_set());
    try {
      const auto forces = fe::node_set_forces(*impl_->assembler, impl_->state, sets);
      for (const MusclePart& m : model_.muscles) rec.force_N[m.key] = forces.at(m.insertion_set()).magnitude;
    } catch (const std::invalid_argument&) {
      // A failed solve from a start with an inverted element (mesh sequencing): no forces.
      if (rec.converged) throw;
    }
  }
  rec.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return rec;
}

double ArmSimulation::stop_moment(double theta) const {
  const double k = options_.stop_stiffness_Nmm_per_rad;
  if (theta > options_.theta_max_deg) return k * rad(theta - options_.theta_max_deg);
  if (theta < options_.theta_min_deg) return k * rad(theta - options_.theta_min_deg);
  return 0.0;
}

namespace {
// The work of `part` counted into `total`, whether part converged or not.
void add_work(StepRecord& total, const StepRecord& part) {
  total.newton_iterations += part.newton_iterations;
  total.failed_increments += part.failed_increments;
  total.assembly_seconds += part.assembly_seconds;
  total.factorization_seconds += part.factorization_seconds;
  total.solve_seconds += part.solve_seconds;
  total.factorizations += part.factorizations;
  total.shifted_factorizations += part.shifted_factorizations;
  total.minres_iterations += part.minres_iterations;
}

void accumulate(StepRecord& total, const StepRecord& part) {
  add_work(total, part);
  total.increments += part.increments;
  total.angle_solves += 1;
  if (part.max_penetration_mm > total.max_penetration_mm) {
    total.max_penetration_mm = part.max_penetration_mm;
    total.deepest_contact = part.deepest_contact;
  }
  if (part.max_muscle_penetration_mm > total.max_muscle_penetration_mm) {
    total.max_muscle_penetration_mm = part.max_muscle_penetration_mm;
    total.deepest_muscle_contact = part.deepest_muscle_contact;
  }
  total.muscle_nodes_in_contact = std::max(total.muscle_nodes_in_contact, part.muscle_nodes_in_contact);
  total.converged = part.converged;
  total.theta_deg = part.theta_deg;
  total.hinge_moment_Nmm = part.hinge_moment_Nmm;
  total.force_N = part.force_N;
  if (!part.converged) total.message = part.message;
}
}  // namespace

StepRecord ArmSimulation::equilibrium(fe::LoadStep loads, double moment) {
  const auto t0 = Clock::now();
  StepRecord total;
  total.name = loads.name;
  auto finish = [&]() {
    total.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    total.hinge_moment_Nmm = moment;
    if (total.converged) total.message.clear();   // failures of retried sub-steps
    return total;
  };
  // One moment-mode solve of `step` from the current state; on failure the state is restored
  // and only the iterations spent are kept.
  auto moment_mode = [&](fe::LoadStep step) {
    const fe::State before = impl_->state;
    step.hinge_angle.reset();
    step.hinge_moment = moment;
    const StepRecord part = run(step);
    if (part.converged) {
      accumulate(total, part);
      return true;
    }
    add_work(total, part);
    impl_->state = before;
    return false;
  };
  // 1. The loads ramped with the hinge free, the arm moving as they grow.
  if (options_.free_ramp && moment_mode(loads)) return finish();
  // 2. The loads with the hinge held where it is, then the hinge released in moment mode.
  loads.hinge_moment.reset();
  loads.hinge_angle = impl_->state.hinge_angle;
  accumulate(total, run(loads));
  if (!total.converged) return finish();
  if (options_.release_in_moment_mode && moment_mode(loads)) return finish();
  const fe::RigidHinge& h = *impl_->problem.hinge;
  const double scale = std::max({std::abs(moment), 100.0,
                                 h.mass * options_.gravity.norm() * (h.centre_of_mass - h.axis_point).norm()});
  const double tol = options_.moment_tolerance * scale;
  // g(θ) = ∂Π/∂θ: reaction − applied moment + stop; the arm turns towards −g.
  auto g_here = [&]() { return impl_->state.hinge_moment - moment + stop_moment(theta_deg()); };
  // Predictor: before the hinge turns by Δ, each muscle node moves by follow × the motion of its
  // muscle's insertion, a linear field along the muscle, so the first Newton iterate is smooth
  // instead of a shear band at the insertions.
  const Eigen::Vector3d n = h.axis_direction.normalized(), c = h.axis_point;
  auto predict = [&](double delta) {
    fe::State& st = impl_->state;
    const fe::Mesh& mesh = impl_->problem.mesh;
    const Eigen::Matrix3d Rd = fe::rotation(n, delta) - Eigen::Matrix3d::Identity();
    std::vector<Eigen::Vector3d> shift;
    for (const MusclePart& m : model_.muscles) {
      const auto& ins = mesh.node_set(m.insertion_set());
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int a : ins) p += mesh.nodes.col(a) + st.displacement.col(a);
      p /= std::max<std::size_t>(ins.size(), 1);
      shift.push_back(Rd * (p - c));
    }
    for (int a = 0; a < mesh.num_nodes(); ++a)
      if (impl_->muscle_of[a] >= 0) st.displacement.col(a) += impl_->follow[a] * shift[impl_->muscle_of[a]];
  };
  // Turns the hinge to `target` in sub-steps (halved on failure, down to 1/8) and returns g there.
  auto g_at = [&](double target, bool* ok) {
    for (int pieces = 1; pieces <= 8; pieces *= 2) {
      const fe::State saved = impl_->state;
      const double start = saved.hinge_angle;
      bool good = true;
      for (int q = 1; q <= pieces && good; ++q) {
        const double next = start + (target - start) * q / pieces;
        if (options_.predictor) predict(next - impl_->state.hinge_angle);
        fe::LoadStep s;
        s.name = loads.name;
        s.hinge_angle = next;
        s.increments = 1;
        accumulate(total, run(s));
        good = total.converged;
      }
      if (good) {
        *ok = true;
        return g_here();
      }
      impl_->state = saved;
    }
    *ok = false;
    return 0.0;
  };
  double a = impl_->state.hinge_angle, ga = g_here();
  if (std::abs(ga) <= tol) return finish();
  const double direction = ga > 0 ? -1.0 : 1.0;
  double step = rad(options_.search_step_deg);
  double b = a, gb = ga;
  bool ok = true;
  for (;;) {   // 3a. follow the arm until the out-of-balance moment changes sign
    b = a + direction * step;
    const double theta_b = model_.theta_ini_deg + deg(b);
    if (theta_b < options_.search_min_deg || theta_b > options_.search_max_deg) {
      total.converged = false;
      total.message = "no equilibrium between " + fmt("%.1f", options_.search_min_deg) + "° and " +
                      fmt("%.1f", options_.search_max_deg) + "° (out-of-balance moment " +
                      fmt("%.4g", ga) + " N·mm)";
      return finish();
    }
    gb = g_at(b, &ok);
    if (!ok) return finish();
    if (std::abs(gb) <= tol) return finish();
    if ((gb > 0) != (ga > 0)) break;
    a = b;
    ga = gb;
    step = std::min(step * 1.5, rad(options_.max_search_step_deg));
  }
  // 3b. Illinois regula falsi on the bracket [a, b]; the last solve is the answer.
  for (int it = 0; it < 60; ++it) {
    const double c = b - gb * (b - a) / (gb - ga);
    const double gc = g_at(c, &ok);
    if (!ok) return finish();
    if (std::abs(gc) <= tol || std::abs(b - a) < 1e-6) return finish();
    if ((gc > 0) != (gb > 0)) {
      a = b;
      ga = gb;
    } else {
      ga *= 0.5;
    }
    b = c;
    gb = gc;
  }
  total.converged = false;
  total.message = "equilibrium search did not converge (out-of-balance moment " + fmt("%.4g", gb) + " N·mm)";
  return finish();
}

StepRecord ArmSimulation::prestretch_step() {
  fe::LoadStep step;
  step.name = "LS-1 pre-stretch";
  for (const MusclePart& m : model_.muscles)
    for (const auto& [region, load] : muscle_loads(m, prestretch_.at(m.key), 0.0)) step.fibre[region] = load;
  step.increments = options_.increments;
  return equilibrium(step, 0.0);
}

StepRecord ArmSimulation::angle_step(const std::string& name, double theta) {
  fe::LoadStep step;
  step.name = name;
  step.hinge_angle = rad(theta - model_.theta_ini_deg);
  step.increments = options_.increments;
  return run(step);
}

StepRecord ArmSimulation::load_step(const std::string& name, double moment, bool gravity,
                                    const std::map<std::string, double>& activation) {
  struct Ramp {
    const MusclePart* muscle;
    double from, to;   // activation at the start and at the end of the step
  };
  std::vector<Ramp> ramps;
  for (const auto& [key, alpha] : activation) {
    const auto it = std::find_if(model_.muscles.begin(), model_.muscles.end(),
                                 [&](const MusclePart& m) { return m.key == key; });
    if (it == model_.muscles.end()) throw std::invalid_argument("activation for unknown muscle '" + key + "'");
    if (!(alpha >= 0.0 && alpha <= 1.0))
      throw std::invalid_argument("activation of '" + key + "' must be in [0, 1]");
    const auto now = impl_->activation.find(key);
    ramps.push_back({&*it, now == impl_->activation.end() ? 0.0 : now->second, alpha});
  }
  // A change of activation is applied in pieces, each followed by the hinge's equilibrium search,
  // so an activating muscle shortens as its force grows instead of being held isometrically where
  // the law is unstable along the fibres (docs/arm.md).
  const bool changes = std::any_of(ramps.begin(), ramps.end(), [](const Ramp& r) { return r.from != r.to; });
  const int pieces = changes ? std::max(1, options_.activation_pieces) : 1;
  StepRecord total;
  total.name = name;
  total.converged = true;
  for (int q = 1; q <= pieces; ++q) {
    const double share = static_cast<double>(q) / pieces;
    fe::LoadStep step;
    step.name = name;
    step.gravity = gravity ? options_.gravity : Eigen::Vector3d::Zero();
    for (const Ramp& r : ramps) {
      const double a = r.from + (r.to - r.from) * share;
      for (const auto& [region, load] : muscle_loads(*r.muscle, prestretch_.at(r.muscle->key), a))
        step.fibre[region] = load;
    }
    // LS-3 (gravity on, no activation changed) starts in smaller increments: the forearm turns
    // by about 30° under it, and the first of 4 increments turned it by 10.6° at the paper's
    // optimum, 7 turn budgets, which Newton could not solve (54 iterations by the
    // pseudo-transient continuation). The turn budget sizes the increments after the first.
    step.increments = !changes && gravity ? std::max(options_.increments, options_.gravity_increments)
                                          : options_.increments;
    const StepRecord part = equilibrium(step, moment);
    const int solves = total.angle_solves;
    accumulate(total, part);
    total.angle_solves = solves + part.angle_solves;
    total.wall_seconds += part.wall_seconds;
    if (!part.converged) {
      if (pieces > 1)
        total.message = "activation piece " + std::to_string(q) + "/" + std::to_string(pieces) + ": " +
                        part.message;
      return total;
    }
    for (const Ramp& r : ramps)   // the state now carries this piece
      impl_->activation[r.muscle->key] = r.from + (r.to - r.from) * share;
  }
  total.message.clear();
  return total;
}

void ArmSimulation::write_vtu(const std::string& directory, double time) {
  if (!impl_->series || impl_->series_dir != directory) {
    impl_->series = std::make_unique<fe::VtuSeries>(directory, "arm");
    impl_->series_dir = directory;
  }
  const fe::Mesh& mesh = impl_->problem.mesh;
  const fe::State reference = impl_->state.initialized ? fe::State{} : fe::reference_state(mesh);
  const fe::State& s = impl_->state.initialized ? impl_->state : reference;
  // Deformed coordinates: docs/render_arm.py turns the forearm bones by the hinge angle it
  // estimates from them (X = x − displacement).
  const Eigen::Matrix3Xd x = mesh.nodes + s.displacement;
  const fe::VtuData data = fe::solution_fields(*impl_->assembler, s);
  impl_->series->write(time, x, mesh.tets, data);
}

namespace {
// Mesh sequencing (run_protocol_sequenced): the state a step starts from instead of the end of
// the step before it (`here`), by step index (0: LS-1 … 5: LS-6), given the summary so far (M_E)
// and the running simulation's FE problem (its capsules).
using StepStart = std::function<std::optional<ArmSimulation::Checkpoint>(
    int step, const ProtocolSummary& so_far, const ArmSimulation::Checkpoint& here, const fe::Problem& problem)>;
// What a step started from a StepStart's state says it started from.
constexpr const char* kCoarseStart = "the coarse mesh's equilibrium";
constexpr const char* kNeighbourStart = "the neighbouring design point's equilibrium";

ProtocolSummary run_protocol_once(const ArmModel& model, const Prestretch& prestretch,
                                  const ProtocolOptions& options, const std::string& vtu_directory,
                                  const StepStart& start_at = nullptr,
                                  std::vector<ArmSimulation::Checkpoint>* ends = nullptr,
                                  const char* start_name = kCoarseStart) {
  const auto t0 = Clock::now();
  ArmSimulation sim(model, prestretch, options);   // validates before any solve
  ProtocolSummary out;
  out.theta_ini = model.theta_ini_deg;
  out.num_nodes = model.mesh.num_nodes();
  out.num_tets = model.mesh.num_tets();
  out.num_equations = sim.num_equations();
  std::map<std::string, double> extensors_on, extensors_off, flexors_on;
  for (const MusclePart& m : model.muscles) {
    if (m.role == MuscleRole::extensor) {
      extensors_on[m.key] = 1.0;
      extensors_off[m.key] = 0.0;
    } else {
      flexors_on[m.key] = 1.0;
    }
  }
  int index = 0;
  auto keep = [&](StepRecord rec) {
    // A converged step is still rejected when a muscle carries far more than it can: the largest
    // active force is PCSA × σ_max ≈ 450 N (triceps), so a force above the limit is a spurious
    // equilibrium (a folded or overstretched tendon layer), not a result.
    for (const auto& [key, f] : rec.force_N) {
      if (!rec.converged) break;
      if (f <= options.max_insertion_force_N) continue;
      rec.converged = false;
      rec.message = "spurious equilibrium: the force through the " + key + " insertion is " +
                    fmt("%.4g", f) + " N, above the limit of " +
                    fmt("%.4g", options.max_insertion_force_N) + " N (max_insertion_force_N)";
    }
    out.steps.push_back(rec);
    if (ends) ends->push_back(sim.checkpoint());
    if (options.after_step) options.after_step(rec);
    if (!vtu_directory.empty() && rec.converged) sim.write_vtu(vtu_directory, ++index);
    if (!rec.converged) {
      out.failed_step = rec.name;
      out.message = rec.message;
    }
    return rec.converged;
  };
  // Step `index` from start_at's state where it gives one; where the step does not converge from
  // there, along its path from the end of the step before it (both attempts' work counted).
  auto from_start = [&](int index, const std::function<StepRecord()>& step) {
    const ArmSimulation::Checkpoint previous = sim.checkpoint();
    const std::optional<ArmSimulation::Checkpoint> start =
        start_at ? start_at(index, out, previous, sim.problem()) : std::optional<ArmSimulation::Checkpoint>{};
    if (!start) return step();
    sim.restore(*start);
    // The start is near this step's equilibrium, under the step's full loads: hold the hinge
    // while Newton takes up what the meshes differ by, then release it (a free hinge turns by
    // tens of degrees in a full Newton step, ProtocolOptions::free_ramp); no cut-backs, which
    // would repeat the same solve with nothing to ramp.
    ProtocolOptions confirm = options;
    confirm.free_ramp = false;
    confirm.increments = 1;
    confirm.solver.min_increment = 1.0;
    // The medium mesh at the paper's optimum: LS-1 from the coarse equilibrium reached 0.072 N
    // after 15 iterations (0.02 N asked), with more than the mesh differences to take up.
    confirm.solver.max_newton_iterations = 40;
    sim.set_options(confirm);
    StepRecord rec = step();
    sim.set_options(options);
    rec.started_from = start_name;
    if (rec.converged) return rec;
    sim.restore(previous);
    StepRecord along = step();
    add_work(along, rec);
    along.wall_seconds += rec.wall_seconds;
    along.started_from = std::string("its path (not converged from ") + start_name + ": " + rec.message + ")";
    return along;
  };
  if (!vtu_directory.empty()) sim.write_vtu(vtu_directory, 0);
  bool ok = keep(from_start(0, [&] { return sim.prestretch_step(); }));
  if (ok) out.theta_ls1 = out.steps.back().theta_deg;
  ok = ok && keep(from_start(1, [&] { return sim.angle_step("LS-2 elbow moment", model.theta_ini_deg); }));
  if (ok) out.elbow_moment_Nmm = out.steps.back().hinge_moment_Nmm;
  ok = ok && keep(from_start(2, [&] { return sim.load_step("LS-3 gravity", out.elbow_moment_Nmm, true, {}); }));
  if (ok) out.theta_ls3 = out.steps.back().theta_deg;
  const ArmSimulation::Checkpoint after_ls3 = sim.checkpoint();
  ok = ok && keep(from_start(3, [&] {
         return sim.load_step("LS-4 extensors", out.elbow_moment_Nmm, true, extensors_on);
       }));
  if (ok) out.theta_ex = out.steps.back().theta_deg;
  if (ok) {
    // LS-5 from LS-3's equilibrium (ProtocolOptions::ls5_from_ls3), else along the path from LS-4.
    StepRecord ls5;
    if (options.ls5_from_ls3) {
      const ArmSimulation::Checkpoint after_ls4 = sim.checkpoint();
      sim.restore(after_ls3);
      ls5 = sim.load_step("LS-5 extensors off", out.elbow_moment_Nmm, true, extensors_off);
      ls5.started_from = "LS-3";
      if (!ls5.converged) sim.restore(after_ls4);
    }
    if (!ls5.converged) {
      const StepRecord tried = ls5;
      ls5 = sim.load_step("LS-5 extensors off", out.elbow_moment_Nmm, true, extensors_off);
      add_work(ls5, tried);   // the attempt from LS-3's state counts, whether it converged or not
      ls5.wall_seconds += tried.wall_seconds;
    }
    ok = keep(ls5);
  }
  ok = ok && keep(from_start(5, [&] { return sim.load_step("LS-6 flexors", out.elbow_moment_Nmm, true, flexors_on); }));
  if (ok) out.theta_fl = out.steps.back().theta_deg;
  out.converged = ok;
  if (ok) {
    // LS-7 (paper eqs. 11-12): rotations measured from Θ_ini.
    out.flexion = out.theta_fl - out.theta_ini;
    out.extension = out.theta_ini - out.theta_ex;
    out.rom = out.flexion + out.extension;
    out.r = out.rom != 0.0 ? out.flexion / out.rom : 0.0;
  }
  out.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return out;
}

// run_protocol with the starts of mesh sequencing; `ends` receives the step end states of the
// attempt reported.
ProtocolSummary run_with_retries(const ArmModel& model, const Prestretch& prestretch,
                                 const ProtocolOptions& options, const std::string& vtu_directory,
                                 const StepStart& start_at, std::vector<ArmSimulation::Checkpoint>* ends,
                                 const char* start_name = kCoarseStart) {
  if (ends) ends->clear();
  ProtocolSummary first = run_protocol_once(model, prestretch, options, vtu_directory, start_at, ends, start_name);
  if (first.converged) return first;
  // Retries from the start, each changing one thing against the first attempt, until one converges.
  std::vector<std::pair<std::string, ProtocolOptions>> retries;
  if (options.retry_without_predictor && options.solver.tangent_predictor) {
    ProtocolOptions o = options;
    o.solver.tangent_predictor = false;
    retries.emplace_back("without the tangent predictor", o);
  }
  if (options.retry_contact_smoothing > options.contact_smoothing) {
    ProtocolOptions o = options;
    o.contact_smoothing = options.retry_contact_smoothing;
    retries.emplace_back("with a wider contact onset", o);
  }
  if (options.wide_retry_contact_smoothing > std::max(options.contact_smoothing, options.retry_contact_smoothing)) {
    ProtocolOptions o = options;
    o.contact_smoothing = options.wide_retry_contact_smoothing;
    retries.emplace_back("with a contact onset of " + fmt("%g", o.contact_smoothing) + " mm", o);
  }
  if (options.retry_activation_pieces > options.activation_pieces) {
    ProtocolOptions o = options;
    o.activation_pieces = options.retry_activation_pieces;
    retries.emplace_back("with " + std::to_string(o.activation_pieces) + " activation pieces", o);
  }
  const std::string first_failure = first.failed_step + ": " + first.message;
  ProtocolSummary last = first;
  double seconds = first.wall_seconds;
  for (const auto& [how, o] : retries) {
    if (ends) ends->clear();
    last = run_protocol_once(model, prestretch, o, vtu_directory, start_at, ends, start_name);
    seconds += last.wall_seconds;
    last.first_attempt_failure = first_failure;
    last.retried = how;
    if (last.converged) break;
  }
  last.wall_seconds = seconds;
  return last;
}

constexpr double kSequencingKeptDepth_mm = 0.2;

// A displacement field of `from` on the mesh of `to`, a model of the same muscles: transferred
// muscle by muscle (fe::transfer_displacement).
Eigen::Matrix3Xd transfer_field(const ArmModel& from, const Eigen::Matrix3Xd& u, const ArmModel& to) {
  std::map<std::string, int> muscle;
  for (std::size_t m = 0; m < to.muscles.size(); ++m) muscle[to.muscles[m].name] = static_cast<int>(m);
  const fe::BodyOfRegion body = [&](const std::string& region) {
    const auto it = muscle.find(region.substr(0, region.find('.')));
    return it == muscle.end() ? -1 : it->second;
  };
  return fe::transfer_displacement(from.mesh, u, to.mesh, body);
}

// The start of step `step` on `to` (problem `to_problem`) from the step end states of `from`
// (coarse_ends, one per step): `here`, the end of the step before it on `to`, plus the change
// the coarse mesh made over the step, transferred, so the finer mesh's own corrections to the
// coarse states are kept (the full transfer of the coarse state where `here` is the reference
// state); the step's loads by region name and its activations.
ArmSimulation::Checkpoint sequenced_start(const ArmModel& from, const std::vector<ArmSimulation::Checkpoint>& coarse_ends,
                                          int step, int before, const ArmSimulation::Checkpoint& here,
                                          const ArmModel& to, const fe::Problem& to_problem) {
  const ArmSimulation::Checkpoint& end = coarse_ends.at(step);
  ArmSimulation::Checkpoint out = end;
  if (here.state.initialized && before >= 0) {
    const ArmSimulation::Checkpoint& begin = coarse_ends.at(before);
    out.state.displacement =
        here.state.displacement + transfer_field(from, end.state.displacement - begin.state.displacement, to);
    out.state.hinge_angle = here.state.hinge_angle + (end.state.hinge_angle - begin.state.hinge_angle);
  } else {
    out.state.displacement = transfer_field(from, end.state.displacement, to);
  }
  // A rounder section pressed against a bone where the coarser one touched it: out of the bone
  // (the medium mesh's triceps over the humerus at the paper's optimum: 1.35 mm deep, 270 N on
  // one node) down to the depth the penalty leaves at equilibrium (the goal: 0.2 mm).
  Eigen::Matrix3Xd x = to.mesh.nodes + out.state.displacement;
  fe::push_out_of_capsules(to_problem, x, out.state.hinge_angle, kSequencingKeptDepth_mm);
  out.state.displacement = x - to.mesh.nodes;
  out.state.loads.fibre.assign(to.mesh.region_names.size(), fe::FibreLoad{});
  for (std::size_t r = 0; r < to.mesh.region_names.size(); ++r)
    out.state.loads.fibre[r] = end.state.loads.fibre.at(from.mesh.region(to.mesh.region_names[r]));
  if (out.state.loads.hinge_mode == fe::HingeMode::angle) out.state.loads.hinge_angle = out.state.hinge_angle;
  return out;
}
}  // namespace

ProtocolSummary run_protocol(const ArmModel& model, const Prestretch& prestretch,
                             const ProtocolOptions& options, const std::string& vtu_directory,
                             StepStates* ends) {
  return run_with_retries(model, prestretch, options, vtu_directory, nullptr, ends);
}

ProtocolSummary run_protocol_from(const ArmModel& model, const Prestretch& prestretch,
                                  const StepStates& neighbour, const ProtocolOptions& options,
                                  const std::string& vtu_directory, StepStates* ends) {
  validate_prestretch(model, prestretch, options);
  constexpr std::size_t kSteps = 6;   // LS-1 … LS-6
  if (neighbour.size() != kSteps)
    throw std::invalid_argument("run_protocol_from: the neighbour has " + std::to_string(neighbour.size()) +
                                " step states, not the 6 of a converged protocol");
  for (const ArmSimulation::Checkpoint& c : neighbour)
    if (!c.state.initialized || c.state.displacement.cols() != model.mesh.num_nodes() ||
        c.state.loads.fibre.size() != model.mesh.region_names.size())
      throw std::invalid_argument("run_protocol_from: the neighbour's step states are not of this mesh");
  const StepStart start_at = [&](int step, const ProtocolSummary& so_far, const ArmSimulation::Checkpoint& here,
                                 const fe::Problem&) -> std::optional<ArmSimulation::Checkpoint> {
    if (step == 4) return std::nullopt;   // LS-5 has LS-3's loads and starts from LS-3's state
    // The neighbour's equilibrium itself, not this point's previous state plus the neighbour's
    // change over the step as mesh sequencing starts: that sum turns this point's forearm muscles
    // by the neighbour's rotation about positions that differ by the two points' angles (3.6° at
    // LS-3 for pre-stretches 0.03 apart, some 19 mm at 300 mm from the hinge), and inverted elements
    // in the first Newton iteration of LS-4 and LS-6 (bench_arm --from, docs/arm.md).
    ArmSimulation::Checkpoint c = neighbour[step];
    // A step sets only what it changes (LS-1 the pre-stretches, LS-4 and LS-6 the activations),
    // so after LS-1 the start carries this point's pre-stretches, not the neighbour's.
    if (here.state.initialized)
      for (std::size_t r = 0; r < c.state.loads.fibre.size(); ++r)
        c.state.loads.fibre[r].prestretch = here.state.loads.fibre.at(r).prestretch;
    if (step >= 2) {   // this point's M_E, from its own LS-2
      c.state.hinge_moment = so_far.elbow_moment_Nmm;
      c.state.loads.hinge_moment = so_far.elbow_moment_Nmm;
    }
    return c;
  };
  return run_with_retries(model, prestretch, options, vtu_directory, start_at, ends, kNeighbourStart);
}

ProtocolSummary run_protocol_sequenced(const ArmModel& model, const ArmModel& coarse,
                                       const Prestretch& prestretch, const ProtocolOptions& options,
                                       const std::string& vtu_directory) {
  validate_prestretch(model, prestretch, options);
  ProtocolOptions on_coarse_options = options;
  on_coarse_options.after_step = nullptr;
  std::vector<ArmSimulation::Checkpoint> coarse_ends;
  const ProtocolSummary on_coarse =
      run_with_retries(coarse, prestretch, on_coarse_options, "", nullptr, &coarse_ends);
  StepStart start_at;
  if (on_coarse.converged)
    start_at = [&](int step, const ProtocolSummary& so_far,
                   const ArmSimulation::Checkpoint& here,
                   const fe::Problem& problem) -> std::optional<ArmSimulation::Checkpoint> {
      if (step == 4) return std::nullopt;   // LS-5 has LS-3's loads and starts from LS-3's state
      // LS-6 follows LS-5, which ends in LS-3's equilibrium.
      ArmSimulation::Checkpoint c =
          sequenced_start(coarse, coarse_ends, step, step == 5 ? 4 : step - 1, here, model, problem);
      if (step >= 2) {   // M_E of this mesh, from its own LS-2
        c.state.hinge_moment = so_far.elbow_moment_Nmm;
        c.state.loads.hinge_moment = so_far.elbow_moment_Nmm;
      }
      return c;
    };
  ProtocolSummary out = run_with_retries(model, prestretch, options, vtu_directory, start_at, nullptr);
  out.coarse.used = true;
  out.coarse.converged = on_coarse.converged;
  out.coarse.num_tets = on_coarse.num_tets;
  out.coarse.r = on_coarse.r;
  out.coarse.theta_ex = on_coarse.theta_ex;
  out.coarse.theta_fl = on_coarse.theta_fl;
  out.coarse.newton_iterations = on_coarse.newton_iterations();
  out.coarse.wall_seconds = on_coarse.wall_seconds;
  out.coarse.message = on_coarse.converged ? "" : on_coarse.failed_step + ": " + on_coarse.message;
  out.wall_seconds += on_coarse.wall_seconds;
  return out;
}

}  // namespace prestretch::arm
