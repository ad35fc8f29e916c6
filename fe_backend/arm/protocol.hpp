#pragma once
// The load-step protocol of one design point on the embedded FE arm (DESIGN.md "Load-step
// protocol", paper 2.3.2): LS-1 pre-stretch → Θ_ls1; LS-2 the hinge driven back to Θ_ini, its
// reaction is the elbow moment M_E, kept applied from then on; LS-3 gravity → Θ_ls3; LS-4
// extensors α = 1 → Θ_Ex; LS-5 extensors off; LS-6 flexors α = 1 → Θ_Fl; LS-7 the flexion ratio
// r = Θ_Fl,rel / (Θ_Fl,rel + Θ_Ex,rel) (paper eqs. 11-12).
//
// Mechanics (paper 2.2.2): the humerus set is fixed; the forearm set (all insertions) is carried
// by the rigid hinge with the forearm's mass; muscles touch the bone capsules through frictionless
// penalty contact; the paper's two elastic bands (E 100 MPa, ν 0.3, 1 mm) over biceps and
// brachioradialis become linear springs from mid-belly surface nodes to the nearest bone, k = E A/L.
// Angles are elbow angles Θ in degrees (Θ = Θ_ini + θ_hinge, positive = flexion).
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/backend.hpp"
#include "fe_backend/fe/problem.hpp"
#include "fe_backend/fe/solver.hpp"

namespace prestretch::arm {

// Design pre-stretches by muscle key (an, bi, ba, br, tr).
using Prestretch = std::map<std::string, double>;

// Newton settings of the arm: equilibrium to 1e-6 of the force scale or 20 mN per dof (the muscle
// forces are 1-100 N; the contact onset and the fibre law's kink at λ_s = 1 leave a residual floor
// of a few mN on coarse meshes), at most 15 iterations and 1/64 of a step per increment so a
// hopeless increment fails fast and the equilibrium search (below) takes over.
fe::SolverOptions arm_solver_options();

struct StepRecord;

struct ProtocolOptions {
  fe::SolverOptions solver = arm_solver_options();   // Newton tolerances, cut-back (callbacks unused)
  int increments = 4;                            // initial increments per load step
  // Initial increments of a free-hinge step that changes no activation with gravity on (LS-3),
  // where more than `increments` (ArmSimulation::load_step). At the paper's optimum 8 took LS-3
  // from 139 to 93 Newton iterations at the same equilibrium on the coarse mesh, and over the
  // 16-point sample the protocol 9 % fewer; on the medium mesh LS-3 took 153 against 119
  // (docs/arm.md "The energy line search", "Medium in revision 2").
  int gravity_increments = 8;
  // The volumetric energy per node or per patch of tets (fe::VolumeAveraging, docs/fe.md §1).
  // Nodal: the DOE and calibration were computed with it, and over the 16-point robustness sample
  // patches converged at 15 points of 16 with more Newton iterations (docs/arm.md).
  fe::VolumeAveraging volume_averaging = fe::VolumeAveraging::nodal;
  // The configuration the fibre law's S^ff(λ_s) belongs to, for every region (fe/material.hpp).
  // unstretched makes σ_max the Cauchy stress at λ_opt, as the paper defines it, and reproduces
  // DESIGN.md's plausibility numbers with the line-of-action yardstick; mesh reads eqs. 4-5
  // literally, the default before model revision 2 (docs/arm.md "The fibre law's frame").
  fe::FibreStressFrame fibre_frame = fe::FibreStressFrame::unstretched;
  Eigen::Vector3d gravity{0.0, -9810.0, 0.0};    // mm/s²: humerus vertical, gravity along −y
  // Penalty contact with the bone capsules: k_c per node (N/mm). The penetration is f/k_c. With
  // the belly section kept to the transition zones (docs/arm_geometry.md) the brachialis wraps
  // the condyles at full extension: in the mesh frame with about 25 N on one node of the coarse
  // mesh (at the paper's optimum LS-4 reached 0.25 mm with 100 N/mm, 0.17 mm with 150 and
  // 0.135 mm with 200, r the same to 3e-4); in the unstretched frame, whose forces are larger,
  // 0.32 mm with 200, 0.22 mm with 300 and 0.17 mm with 400, r the same to 4e-4 (docs/arm.md).
  // 200 before model revision 2.
  bool contact = true;
  double contact_stiffness = 400.0;
  double contact_smoothing = 0.02;               // mm: rounded onset of the penalty force
  // Muscle–muscle contact (fe/surface_contact.hpp): the free surface nodes of each muscle against
  // the boundary of every other muscle, same k_c. Pairs closer than the search radius where an
  // FE solve starts are its candidates; depths above max_depth (under half the thinnest tendon)
  // are taken for the far side and ignored. LS-3 turns the forearm by up to about 45° in one
  // solve, and the biceps then slides along the brachialis by more than 10 mm: with a 5 or 10 mm
  // radius brachialis nodes passed 1.2-1.5 mm into the biceps at 6 of the 16 robustness points
  // (seen only from LS-4 on, whose solve found them again); with 20 mm they stay out (docs/arm.md).
  bool muscle_contact = true;
  // The muscle contact's tangent with the master triangles' turning (fe/surface_contact.hpp);
  // false: the slave-node approximation (flag slave-contact-tangent).
  bool exact_contact_tangent = true;
  // Following frames (fe::RigidHinge::follow_length, mm; 0: off; backend key follow_mm): the
  // muscle nodes within this distance of the forearm's attachments turn with the hinge in the
  // Newton unknowns (docs/fe.md §2), the same equilibria on other Newton paths. Over the 16-point
  // robustness sample with regularized pivots 16,402 → 11,114 Newton iterations (120 mm: 11,913,
  // and point 5 on another path), every point converged, r the same to 0.001; 120 mm without them
  // converged the first 88 of the 150 DOE points at the first attempt with r the same to 5e-4
  // (docs/arm.md "Following frames").
  double follow_length_mm = 60.0;
  // And the muscle nodes past the elbow (mm; 0: off; backend key follow_past_elbow_mm): along
  // the line from each muscle's origin to its insertion, a node beyond the point nearest the
  // hinge's axis point follows with weight (distance beyond it) / this length, at most 1, or its
  // follow_length weight where that is larger (fe::RigidHinge::follow_weights). The
  // brachioradialis belly lies along the forearm, 60-200 mm from its insertion, and turns with
  // it: in LS-3 the secant missed a node of it by 0.14-0.25 mm per increment, and two of the
  // 4-5 Newton iterations of each increment went to that (docs/arm.md "Following frames past
  // the elbow").
  double follow_past_elbow_mm = 60.0;
  double muscle_contact_stiffness = 0.0;         // N/mm per node; 0: contact_stiffness
  double muscle_contact_search_mm = 20.0;
  double muscle_contact_max_depth_mm = 1.5;
  // The elastic bands: modulus (MPa), thickness and width (mm) of each band; springs from
  // `band_nodes` mid-belly surface nodes of biceps and brachioradialis to the nearest bone.
  bool bands = true;
  double band_modulus = 100.0, band_thickness = 1.0, band_width = 10.0;
  int band_nodes = 8;
  double lower_bound = 0.05, upper_bound = 0.45;   // paper Table 5
  // Free-hinge steps (LS-1, LS-3 … LS-6) take the first of these that converges (docs/arm.md):
  // 1. free_ramp: one FE solve in moment mode (θ an unknown, the elbow stops in the moment
  //    balance), the step's loads and the hinge moment ramped together, so the arm moves while
  //    they grow;
  // 2. the loads ramped with the hinge held, then, with release_in_moment_mode, one moment-mode
  //    solve that ramps the hinge moment from the holding reaction to the applied one;
  // 3. from the held state, the angle search: the hinge followed in angle mode in the direction
  //    the out-of-balance moment turns it, to the first angle where the reaction equals the
  //    applied moment (stepping, then Illinois regula falsi).
  // A full Newton step on θ overshoots by tens of degrees (the forearm's condensed stiffness is a
  // few N·mm/deg against a gravity moment of ~2700 N·mm); in moment mode the solver's
  // pseudo-transient continuation damps it (fe/solver.hpp). Elbow stops as the yardstick
  // (olecranon, paper 2.3.1): a stiff rotational spring outside [theta_min_deg, theta_max_deg].
  bool free_ramp = true;
  bool release_in_moment_mode = true;
  double search_step_deg = 4.0, max_search_step_deg = 8.0;
  double moment_tolerance = 1e-4;    // relative to max(|M|, forearm weight moment, 100 N·mm)
  double theta_min_deg = -10.0, theta_max_deg = 150.0;
  double stop_stiffness_Nmm_per_rad = 1e5;
  double search_min_deg = -60.0, search_max_deg = 200.0;   // no equilibrium in between: failed
  // Linear-along-the-muscle predictor of each hinge move (off: it stretches the stiff tendons and
  // made the first iterate worse on the stand-in arm).
  bool predictor = false;
  // Activation changes are applied in this many pieces, each with its own equilibrium search.
  int activation_pieces = 8;
  // LS-5 has LS-3's loads (gravity, M_E, no activation), so its quasi-static path from LS-4 ends
  // in LS-3's equilibrium: over the 16-point robustness sample within 0.0022° of Θ_ls3, at 13 % of
  // the Newton iterations (docs/arm.md). With this on, LS-5 starts from LS-3's state and Newton
  // confirms the equilibrium under LS-5's loads; where it does not converge, LS-5 follows the
  // path from LS-4 as with this off.
  bool ls5_from_ls3 = true;
  // A step whose force through some insertion exceeds this fails (run_protocol): about 20× the
  // largest PCSA × σ_max.
  double max_insertion_force_N = 1e4;
  // A design point that fails is run again from the start, each retry changing one thing against
  // the first attempt, in this order, until one converges (run_protocol; the result names the
  // retry that converged and keeps the first attempt's failure).
  // 1. Without the FE tangent predictor (fe::SolverOptions::tangent_predictor; false: no such
  //    retry). The predictor changes the path of the hinge searches: DOE point 3 of
  //    examples/elbow/arm-doe150.toml (mesh frame) fails with it in LS-4's last activation piece,
  //    also with the wider onset, and converges without it (docs/arm.md).
  bool retry_without_predictor = true;
  // 2. With this rounded contact onset (mm; 0 or not above contact_smoothing: no such retry).
  //    Node-on-muscle contact can leave Newton cycling between contact states with a narrow onset
  //    (docs/arm.md); a wider one smooths it at the price of a deeper penetration (0.14 mm at the
  //    DOE point where it was needed).
  double retry_contact_smoothing = 0.1;
  // 3. With this much wider onset (mm; 0 or not above retry_contact_smoothing: no such retry). A
  //    weak brachialis pressed by a taut biceps in LS-4 (DOE points 19, 69 and 124 of
  //    examples/elbow/arm-doe150-unstretched.toml) fails with the onsets above, 69 and 124 also
  //    with 16 activation pieces; with 0.25 mm all three converge at the first attempt,
  //    penetrating at most 0.18 mm (without muscle contact point 124 converges at once;
  //    docs/arm.md "The fibre law's frame"). The penetration grows by about half the onset, so
  //    it is not the default.
  double wide_retry_contact_smoothing = 0.25;
  // 4. With this many activation pieces (0 or not above activation_pieces: no such retry).
  //    Smaller pieces let the muscles shorten in smaller steps as they activate: DOE point 19
  //    (with the slave-node contact tangent) fails in LS-4's last piece with 8, also after
  //    retries 1 and 2, and converges with 16 as with retry 3.
  int retry_activation_pieces = 16;
  // Called as each load step of run_protocol ends (progress of a long run).
  std::function<void(const StepRecord&)> after_step;
};

struct StepRecord {
  std::string name;
  bool converged = false;
  double theta_deg = 0.0;                        // elbow angle at the end of the step
  double hinge_moment_Nmm = 0.0;                 // applied (moment mode) or reaction (LS-2)
  std::map<std::string, double> force_N;         // per muscle key: |force through the insertion|
  int newton_iterations = 0, increments = 0, failed_increments = 0;
  int angle_solves = 0;                          // FE solves of the equilibrium search
  double max_penetration_mm = 0.0;               // over the step's converged increments
  std::string deepest_contact;                   // capsule or muscle pair of the largest penetration
  double max_muscle_penetration_mm = 0.0;        // muscle into muscle, over the converged increments
  int muscle_nodes_in_contact = 0;               // most nodes in muscle–muscle contact at once
  std::string deepest_muscle_contact;            // "slave/master" muscles of the deepest one
  double wall_seconds = 0.0;
  // Parts of wall_seconds spent in the FE solver, failed attempts included (fe::StepSummary).
  double assembly_seconds = 0.0, factorization_seconds = 0.0, solve_seconds = 0.0;
  // Linear-solver work (fe::StepSummary): numeric factorizations, those of an indefinite tangent
  // (a shifted or regularized factor, fe::CholmodOptions), and the MINRES iterations that solved
  // with such a factor.
  int factorizations = 0, shifted_factorizations = 0;
  long minres_iterations = 0;
  std::string message;                           // failure report
  std::string started_from;                      // the step whose end state it started from, if
                                                 // not the one before it (LS-5: LS-3)
  nlohmann::json to_json() const;
};

struct ProtocolSummary {
  bool converged = false;
  std::string failed_step, message;
  double theta_ini = 0, theta_ls1 = 0, elbow_moment_Nmm = 0, theta_ls3 = 0, theta_ex = 0, theta_fl = 0;
  double flexion = 0, extension = 0, rom = 0, r = 0;
  std::vector<StepRecord> steps;
  int num_nodes = 0, num_tets = 0, num_equations = 0;
  double wall_seconds = 0.0;                 // all attempts where it was retried
  // Non-empty when this is a retry (ProtocolOptions::retry_without_predictor,
  // retry_contact_smoothing): the first attempt's failed step and reason.
  std::string first_attempt_failure;
  // How the attempt reported here differs from the first ("without the tangent predictor", "with a
  // wider contact onset"; empty for the first attempt).
  std::string retried;
  // Mesh sequencing (run_protocol_sequenced): the run on the coarse mesh whose step equilibria
  // started the steps here. Its wall time is counted in wall_seconds.
  struct Sequencing {
    bool used = false, converged = false;
    int num_tets = 0, newton_iterations = 0;
    double r = 0, theta_ex = 0, theta_fl = 0, wall_seconds = 0;
    std::string message;   // where it failed (then every step here followed its path)
  };
  Sequencing coarse;
  nlohmann::json to_json() const;          // the `arm run` result keys
  std::string report() const;              // a table for the terminal
  int newton_iterations() const;           // over all steps, failed attempts included
  // theta_*, M_E, flexion, extension, rom, r, F_<key>_ls4, F_<key>_ls6.
  fe_backend::NamedValues responses() const;
};

// Throws std::invalid_argument (before any solve) for a key that is not a muscle of the model, a
// muscle without a value, or a value outside [lower_bound, upper_bound].
void validate_prestretch(const ArmModel& model, const Prestretch& prestretch,
                         const ProtocolOptions& options = {});

// "an=0.41,bi=0.15,..." → map; throws naming the malformed item.
Prestretch parse_prestretch(const std::string& text);

// The FE problem of the arm without load steps: regions of Table 2 with the fibre field, humerus
// fixed, hinge with the forearm, contact capsules, band springs.
fe::Problem arm_problem(const ArmModel& model, const ProtocolOptions& options);

// Region targets of one muscle: pre-stretch of Table 4 (tendon, transition) or the design value
// (belly), and activation α.
std::map<std::string, fe::FibreLoad> muscle_loads(const MusclePart& muscle, double belly_prestretch,
                                                  double activation);

// A running simulation of the arm: load steps are applied one after another, continuing the
// state, each reported with the elbow angle, muscle forces and contact penetration.
class ArmSimulation {
 public:
  ArmSimulation(const ArmModel& model, const Prestretch& prestretch, const ProtocolOptions& options);
  ~ArmSimulation();
  ArmSimulation(const ArmSimulation&) = delete;
  ArmSimulation& operator=(const ArmSimulation&) = delete;

  // Pre-stretch in all regions (LS-1), moment 0.
  StepRecord prestretch_step();
  // The hinge driven to Θ (deg) in angle mode (LS-2); the reaction is in hinge_moment_Nmm.
  StepRecord angle_step(const std::string& name, double theta_deg);
  // Keep the moment M (N·mm) and optionally switch gravity on and set activations by muscle key;
  // the arm then moves to its equilibrium (ProtocolOptions, free-hinge steps).
  StepRecord load_step(const std::string& name, double moment_Nmm, bool gravity,
                       const std::map<std::string, double>& activation);
  // Elbow-stop moment (N·mm, the derivative of the stop energy) at elbow angle Θ (deg).
  double stop_moment(double theta_deg) const;

  double theta_deg() const;
  int num_equations() const;
  const fe::State& state() const;
  const fe::Problem& problem() const;
  const ArmModel& model() const { return model_; }
  // Writes one VTU per call (deformed coordinates, displacement, fibre, λ_C, region) to a series.
  void write_vtu(const std::string& directory, double time);

  // The state between steps (displacements, θ, loads, activations), to start a later step from.
  struct Checkpoint {
    fe::State state;
    std::map<std::string, double> activation;
  };
  Checkpoint checkpoint() const;
  void restore(const Checkpoint& c);
  // The options of the steps from here on. The FE problem keeps the contact, band and volume
  // settings it was built with.
  void set_options(const ProtocolOptions& options) { options_ = options; }
  const ProtocolOptions& options() const { return options_; }

 private:
  StepRecord run(fe::LoadStep step);
  StepRecord equilibrium(fe::LoadStep loads, double moment_Nmm);
  struct Impl;
  const ArmModel& model_;
  Prestretch prestretch_;
  ProtocolOptions options_;
  Impl* impl_ = nullptr;
};

// The end states of LS-1 … LS-6 of a converged run (LS-5 included), by step index: what
// run_protocol_from starts a nearby design point's steps from.
using StepStates = std::vector<ArmSimulation::Checkpoint>;

// LS-1 … LS-7. Never throws for a non-converging step (reported failed, with the step and reason);
// throws std::invalid_argument for bad pre-stretches before any solve. With a non-empty
// vtu_directory it writes a VTU series (one file per load step). With `ends` it also returns the
// step end states of the attempt it reports, one per step it ran (a failed step's included).
ProtocolSummary run_protocol(const ArmModel& model, const Prestretch& prestretch,
                             const ProtocolOptions& options = {}, const std::string& vtu_directory = "",
                             StepStates* ends = nullptr);

// Mesh sequencing (the grid sequencing of PETSc's SNES): LS-1 … LS-6 along the load path on
// `coarse`, then each step on `model` by Newton from the coarse mesh's equilibrium at the end of
// that step, transferred muscle by muscle (fe::transfer_displacement; LS-3 … LS-6 with this mesh's
// own M_E from its LS-2). The equilibria of a hyperelastic body with frictionless contact do not
// depend on the path that reached them, so where both converge to the same branch the result is
// that of run_protocol on `model`, without following the path on the expensive mesh. A step that
// does not converge from the transferred state follows its path from this mesh's previous step;
// where the coarse run fails, every step does. `coarse` must have the muscles of `model`.
ProtocolSummary run_protocol_sequenced(const ArmModel& model, const ArmModel& coarse,
                                       const Prestretch& prestretch, const ProtocolOptions& options = {},
                                       const std::string& vtu_directory = "");

// A design point's protocol started from a nearby design point's equilibria on the same mesh:
// each step (LS-5 apart, which starts from LS-3) by Newton from the neighbour's end of that step
// under this point's own loads and M_E, the hinge held and then released as mesh sequencing does
// (run_protocol_sequenced). A step that does not converge from there follows its path from this
// point's previous step. Where both reach the same branch the result is that of run_protocol;
// where the active muscles allow two equilibria it may be the other one (docs/arm.md "Starts from
// a neighbouring design point"). `neighbour` holds the six step ends of a converged run_protocol
// on `model`; throws std::invalid_argument where it does not hold six states of this mesh, and
// for bad pre-stretches, before any solve.
ProtocolSummary run_protocol_from(const ArmModel& model, const Prestretch& prestretch,
                                  const StepStates& neighbour, const ProtocolOptions& options = {},
                                  const std::string& vtu_directory = "", StepStates* ends = nullptr);

}  // namespace prestretch::arm
