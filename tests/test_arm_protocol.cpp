// The load-step protocol on a small stand-in arm: one flexor (biceps) and one extensor (triceps)
// spindle across a hinge, humerus and forearm capsules. Physiology checks (flexors flex,
// extensors extend, gravity extends with the humerus vertical, more biceps pre-stretch gives more
// flexion, the antagonist's passive force rises as it is stretched), LS-2 holds Θ_ini, the
// protocol's bookkeeping (eqs. 11-12), a restored state, the band springs, and bad input before
// any solve.
#include <gtest/gtest.h>

#include <set>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "fe_backend/arm/protocol.hpp"
#include "fe_backend/arm/scenarios.hpp"
#include "fe_backend/fe/cholmod_solver.hpp"
#include "fe_backend/fe/contact.hpp"

using namespace prestretch;
using namespace prestretch::arm;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Appends a spindle from `origin` to `insertion` (reference pose) as muscle `name`.
void add_spindle(ArmModel& m, const std::string& name, const std::string& key, MuscleRole role,
                 const Eigen::Vector3d& origin, const Eigen::Vector3d& insertion, double radius,
                 double tendon_pre, double transition_pre) {
  fe::SpindleOptions so;
  so.length = (insertion - origin).norm();
  so.belly_radius = radius;
  so.tendon_radius = 3.0;
  so.refinement = 0.45;
  const fe::Mesh s = fe::spindle_mesh(so);
  const Eigen::Vector3d u = (insertion - origin).normalized();
  const Eigen::Vector3d v = Eigen::Vector3d::UnitZ().cross(u).normalized();
  const Eigen::Vector3d w = u.cross(v);
  Eigen::Matrix3d R;
  R << v, w, u;   // e_z -> u, right-handed: tet orientation is kept
  const int offset = m.mesh.num_nodes();
  const int region_offset = static_cast<int>(m.mesh.region_names.size());
  Eigen::Matrix3Xd nodes(3, offset + s.num_nodes());
  if (offset) nodes.leftCols(offset) = m.mesh.nodes;
  for (int a = 0; a < s.num_nodes(); ++a) nodes.col(offset + a) = origin + R * s.nodes.col(a);
  m.mesh.nodes = nodes;
  for (std::size_t e = 0; e < s.tets.size(); ++e) {
    auto t = s.tets[e];
    for (int& a : t) a += offset;
    m.mesh.tets.push_back(t);
    m.mesh.tet_region.push_back(region_offset + s.tet_region[e]);
    m.tet_fibre.push_back(u);
  }
  for (const std::string& r : s.region_names) m.mesh.region_names.push_back(name + "." + r);
  for (const auto& [set, list] : s.node_sets) {
    std::vector<int> shifted;
    for (int a : list) shifted.push_back(a + offset);
    m.mesh.node_sets[name + "." + set] = shifted;
  }
  MusclePart part;
  part.name = name;
  part.key = key;
  part.role = role;
  part.tendon_prestretch = tendon_pre;
  part.transition_prestretch = transition_pre;
  m.muscles.push_back(part);
}

// Elbow at the origin, axis +z (positive = flexion), humerus along +y, forearm at Θ_ini.
ArmModel standin_arm() {
  ArmModel m;
  m.mesh.nodes.resize(3, 0);
  const double ini = 62.1 * kPi / 180.0;
  const Eigen::Vector3d forearm(std::sin(ini), -std::cos(ini), 0.0);
  const Eigen::Vector3d anterior = Eigen::Vector3d::UnitZ().cross(forearm);   // flexion side of the forearm
  add_spindle(m, "biceps", "bi", MuscleRole::flexor, {30, 170, 0}, 42.0 * forearm + 12.0 * anterior, 11.0,
              0.00805, 0.03005);
  add_spindle(m, "triceps", "tr", MuscleRole::extensor, {-26, 170, 0},
              Eigen::Vector3d(-20.0 * forearm.x() - 6.0, -20.0 * forearm.y() + 4.0, 0), 11.0, 0.0095, 0.0146);
  std::vector<int> humerus, forearm_nodes;
  for (const auto& mp : m.muscles) {
    for (int a : m.mesh.node_sets.at(mp.origin_set())) humerus.push_back(a);
    for (int a : m.mesh.node_sets.at(mp.insertion_set())) forearm_nodes.push_back(a);
  }
  std::sort(humerus.begin(), humerus.end());
  std::sort(forearm_nodes.begin(), forearm_nodes.end());
  m.mesh.node_sets["humerus"] = humerus;
  m.mesh.node_sets["forearm"] = forearm_nodes;
  m.humerus.push_back({"humerus.shaft", {0, 25, 0}, {0, 280, 0}, 6.0});
  m.forearm.push_back({"ulna.shaft", 12.0 * forearm, 250.0 * forearm, 7.0});
  m.hinge_point = Eigen::Vector3d::Zero();
  m.hinge_axis = Eigen::Vector3d::UnitZ();
  m.theta_ini_deg = 62.1;
  m.forearm_centre_of_mass = 181.5 * forearm;
  fe::check_mesh(m.mesh);
  return m;
}

const ArmModel& standin() {
  static const ArmModel model = standin_arm();
  return model;
}

}  // namespace

// The stand-in's two thin spindles hold the forearm far less than the five muscles of the arm:
// at full gravity it falls by tens of degrees and its coarse spindles then crush elements near
// the insertions. A two-hundredth of g and small activations keep the motions to a few degrees;
// the checks are about directions and bookkeeping. (The full protocol at α = 1 does not yet
// converge on this stand-in: docs/arm.md, known problems.)
ProtocolOptions standin_options() {
  ProtocolOptions o;
  o.gravity = Eigen::Vector3d(0, -9810.0 / 200.0, 0);
  return o;
}

struct PassiveStart {
  StepRecord ls1, ls2, ls3;
};

PassiveStart passive_steps(ArmSimulation& sim) {
  PassiveStart p;
  p.ls1 = sim.prestretch_step();
  EXPECT_TRUE(p.ls1.converged) << p.ls1.message;
  p.ls2 = sim.angle_step("LS-2 elbow moment", 62.1);
  EXPECT_TRUE(p.ls2.converged) << p.ls2.message;
  p.ls3 = sim.load_step("LS-3 gravity", p.ls2.hinge_moment_Nmm, true, {});
  EXPECT_TRUE(p.ls3.converged) << p.ls3.message;
  return p;
}

TEST(ArmProtocol, PassiveStepsHoldThetaIniAndGravityExtends) {
  ArmSimulation sim(standin(), {{"bi", 0.1}, {"tr", 0.1}}, standin_options());
  const PassiveStart p = passive_steps(sim);
  // LS-2 drives the hinge back to Θ_ini; its reaction is the moment that held LS-1's state.
  EXPECT_NEAR(p.ls2.theta_deg, 62.1, 1e-9);
  EXPECT_NE(p.ls1.theta_deg, 62.1);
  // Gravity alone (humerus vertical, forearm below the horizontal) extends the elbow.
  EXPECT_LT(p.ls3.theta_deg, 62.1 - 0.05);
  for (const StepRecord* r : {&p.ls1, &p.ls2, &p.ls3}) {
    EXPECT_LT(r->max_penetration_mm, 0.2) << r->name;
    // The FE solver's time split is carried over and is a part of the step's wall time.
    EXPECT_GT(r->assembly_seconds, 0.0) << r->name;
    EXPECT_GT(r->factorization_seconds, 0.0) << r->name;
    EXPECT_LE(r->assembly_seconds + r->factorization_seconds + r->solve_seconds, r->wall_seconds) << r->name;
  }
}

TEST(ArmProtocol, FlexorsFlexExtensorsExtendAntagonistStretched) {
  ArmSimulation sim(standin(), {{"bi", 0.1}, {"tr", 0.1}}, standin_options());
  const PassiveStart p = passive_steps(sim);
  const double M = p.ls2.hinge_moment_Nmm;
  const StepRecord flex = sim.load_step("biceps", M, true, {{"bi", 0.05}});
  ASSERT_TRUE(flex.converged) << flex.message;
  EXPECT_GT(flex.theta_deg, p.ls3.theta_deg + 0.5);   // flexors alone flex
  // The antagonist (triceps) is stretched by the flexion: its passive force rises.
  EXPECT_GT(flex.force_N.at("tr"), p.ls3.force_N.at("tr"));
  const StepRecord off = sim.load_step("off", M, true, {{"bi", 0.0}});
  ASSERT_TRUE(off.converged) << off.message;
  // Switched off, the forearm falls back towards LS-3. Not all the way: at 1/200 g the thin
  // spindles hold the forearm in more than one equilibrium (the same loads give 57.9° on the way
  // up and 59–60° on the way back, each a converged, repeatable state). On the coarse arm LS-5
  // returns to LS-3 exactly (test_arm_coarse_protocol).
  EXPECT_LT(off.theta_deg, flex.theta_deg - 1.0);
  EXPECT_GT(off.theta_deg, p.ls3.theta_deg - 0.4);
  const StepRecord ext = sim.load_step("triceps", M, true, {{"tr", 0.05}});
  ASSERT_TRUE(ext.converged) << ext.message;
  EXPECT_LT(ext.theta_deg, p.ls3.theta_deg - 0.5);    // extensors alone extend
  EXPECT_GT(ext.force_N.at("tr"), p.ls3.force_N.at("tr"));
}

TEST(ArmProtocol, RestoredCheckpointIsTheEquilibriumOfTheSameLoads) {
  // What LS-5 from LS-3's state does (ProtocolOptions::ls5_from_ls3): after an activation the
  // state of LS-3 is restored, and the step that switches the activation off again (the loads
  // of LS-3) finds it in equilibrium: Newton needs no iteration and the angle and forces are
  // LS-3's. Only the activation's end value matters, so the step is not cut into pieces.
  ArmSimulation sim(standin(), {{"bi", 0.1}, {"tr", 0.1}}, standin_options());
  const PassiveStart p = passive_steps(sim);
  const double M = p.ls2.hinge_moment_Nmm;
  const ArmSimulation::Checkpoint after_ls3 = sim.checkpoint();
  const StepRecord flex = sim.load_step("biceps", M, true, {{"bi", 0.05}});
  ASSERT_TRUE(flex.converged) << flex.message;
  ASSERT_GT(flex.theta_deg, p.ls3.theta_deg + 0.5);
  sim.restore(after_ls3);
  EXPECT_EQ(sim.theta_deg(), p.ls3.theta_deg);
  const StepRecord off = sim.load_step("off", M, true, {{"bi", 0.0}});
  ASSERT_TRUE(off.converged) << off.message;
  EXPECT_EQ(off.newton_iterations, 0);
  EXPECT_EQ(off.angle_solves, 1);   // one FE solve: no activation pieces
  EXPECT_NEAR(off.theta_deg, p.ls3.theta_deg, 1e-12);
  for (const auto& [key, f] : p.ls3.force_N) EXPECT_NEAR(off.force_N.at(key), f, 1e-9 * (1.0 + f)) << key;
}

TEST(ArmProtocol, LargerBicepsPrestretchGivesMoreFlexion) {
  double flexion[2];
  const double bi[2] = {0.05, 0.15};
  for (int k = 0; k < 2; ++k) {
    ArmSimulation sim(standin(), {{"bi", bi[k]}, {"tr", 0.1}}, standin_options());
    const PassiveStart p = passive_steps(sim);
    const StepRecord flex = sim.load_step("biceps", p.ls2.hinge_moment_Nmm, true, {{"bi", 0.05}});
    ASSERT_TRUE(flex.converged) << flex.message;
    flexion[k] = flex.theta_deg - p.ls3.theta_deg;
  }
  // Both on the ascending limb: more pre-stretch, more active stress for the same α.
  EXPECT_GT(flexion[1], flexion[0] + 0.2);
}

TEST(ArmProtocol, BadInputIsRejectedBeforeAnySolve) {
  EXPECT_THROW(run_protocol(standin(), {{"bi", 0.5}, {"tr", 0.3}}), std::invalid_argument);
  EXPECT_THROW(run_protocol(standin(), {{"bi", 0.2}, {"tr", 0.3}, {"xx", 0.2}}), std::invalid_argument);
  EXPECT_THROW(run_protocol(standin(), {{"bi", 0.2}}), std::invalid_argument);
  EXPECT_THROW(parse_prestretch("bi=0.2,tr"), std::invalid_argument);
  EXPECT_THROW(parse_prestretch("bi=abc"), std::invalid_argument);
  const Prestretch p = parse_prestretch("an=0.41137,bi=0.1574");
  EXPECT_DOUBLE_EQ(p.at("an"), 0.41137);
  try {
    run_protocol(standin(), {{"bi", 0.04}, {"tr", 0.3}});
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bi=0.04"), std::string::npos) << e.what();
  }
}

// A converged step whose insertion force is beyond what a muscle can carry ends the protocol
// (the guard against spurious equilibria, ProtocolOptions::max_insertion_force_N). With a limit
// below the stand-in's LS-1 forces it must fire there and name the muscle; the point is then
// retried (ProtocolOptions::retry_without_predictor, retry_contact_smoothing,
// wide_retry_contact_smoothing, retry_activation_pieces).
TEST(ArmProtocol, ImplausibleInsertionForceFailsTheStep) {
  ProtocolOptions o = standin_options();
  ArmSimulation sim(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o);
  const StepRecord ls1 = sim.prestretch_step();
  ASSERT_TRUE(ls1.converged) << ls1.message;
  const double largest = std::max(ls1.force_N.at("bi"), ls1.force_N.at("tr"));
  ASSERT_GT(largest, 0.0);
  o.max_insertion_force_N = 0.5 * largest;
  const ProtocolSummary s = run_protocol(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o);
  EXPECT_FALSE(s.converged);
  EXPECT_EQ(s.failed_step, ls1.name);
  EXPECT_NE(s.message.find("spurious equilibrium"), std::string::npos) << s.message;
  const std::string key = ls1.force_N.at("bi") > o.max_insertion_force_N ? "bi" : "tr";
  EXPECT_NE(s.message.find("the " + key + " insertion"), std::string::npos) << s.message;
  // A failed point is run once more without the tangent predictor, then with the wider contact
  // onset, then with the much wider one, then with more activation pieces; this one fails all
  // five, the summary reports the last and keeps why the first failed.
  EXPECT_NE(s.first_attempt_failure.find("spurious equilibrium"), std::string::npos);
  EXPECT_EQ(s.retried, "with 16 activation pieces");
  EXPECT_EQ(s.to_json().at("retried"), "with 16 activation pieces");
  // The summary names the BLAS kernels its Newton counts belong to.
  EXPECT_EQ(s.to_json().at("blas_kernels"), prestretch::fe::blas_kernels());
  EXPECT_NE(s.report().find("retried with 16 activation pieces"), std::string::npos);
  o.retry_activation_pieces = 0;
  EXPECT_EQ(run_protocol(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o).retried, "with a contact onset of 0.25 mm");
  o.wide_retry_contact_smoothing = 0.0;
  EXPECT_EQ(run_protocol(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o).retried, "with a wider contact onset");
  o.retry_contact_smoothing = 0.0;
  o.wide_retry_contact_smoothing = 0.0;
  const ProtocolSummary without = run_protocol(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o);
  EXPECT_EQ(without.retried, "without the tangent predictor");
  EXPECT_NE(without.first_attempt_failure.find("spurious equilibrium"), std::string::npos);
  o.retry_without_predictor = false;
  EXPECT_TRUE(run_protocol(standin(), {{"bi", 0.1}, {"tr", 0.1}}, o).first_attempt_failure.empty());
}

TEST(ArmProtocol, BandSpringsFollowEAOverL) {
  const ProtocolOptions o;
  const fe::Problem p = arm_problem(standin(), o);
  int bands = 0;
  for (const auto& s : p.springs) {
    ASSERT_EQ(s.name, "biceps.band");   // the stand-in has no brachioradialis
    const double L = (p.mesh.nodes.col(s.node) - s.anchor).norm();
    EXPECT_NEAR(s.stiffness, o.band_modulus * o.band_width * o.band_thickness / (std::max(L, 1.0) * o.band_nodes),
                1e-12);
    ++bands;
  }
  EXPECT_EQ(bands, o.band_nodes);
  EXPECT_EQ(p.contacts.size(), 2u);
}

TEST(ArmProtocol, EveryMusclePairGetsSurfaceContact) {
  // Two muscles: each one's free surface nodes against the other's boundary, none tied to a bone.
  ProtocolOptions o;
  const fe::Problem p = arm_problem(standin(), o);
  ASSERT_EQ(p.surface_contacts.size(), 2u);
  const ArmModel& m = standin();
  std::set<int> tied;
  for (const std::string& set : {m.humerus_set, m.forearm_set})
    for (int a : p.mesh.node_set(set)) tied.insert(a);
  for (const fe::SurfaceContact& c : p.surface_contacts) {
    EXPECT_EQ(c.master_regions.size(), 5u) << c.name;
    EXPECT_DOUBLE_EQ(c.stiffness, o.contact_stiffness);
    const std::vector<int>& slaves = p.mesh.node_set(c.node_set);
    EXPECT_FALSE(slaves.empty()) << c.name;
    for (int a : slaves) EXPECT_EQ(tied.count(a), 0u) << c.name << " node " << a;
  }
  o.muscle_contact = false;
  EXPECT_TRUE(arm_problem(standin(), o).surface_contacts.empty());
}

TEST(ArmScenarios, Table7HasThePublishedRowsAndFilesAreChecked) {
  const auto t7 = table7_scenarios();
  ASSERT_EQ(t7.size(), 30u);   // AS 4 ... AS 33
  EXPECT_EQ(t7.front().name, "AS 4");
  EXPECT_EQ(t7.front().activation.at("bi"), 1.0);
  EXPECT_DOUBLE_EQ(t7[23].paper_delta_theta_deg, -57.7);   // AS 27 (LS-4)
  const auto path = std::filesystem::temp_directory_path() / "arm_scenarios_bad.csv";
  {
    std::ofstream f(path);
    f << "name,bi,tr\nflex,1,0\nbad,1,2\n";
  }
  try {
    read_scenarios(path);
    ADD_FAILURE() << "accepted an activation of 2";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(":3:"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);
}

TEST(ArmScenarios, StandInSequenceReportsDeltaThetaAndForces) {
  std::vector<ActivationScenario> seq(2);
  seq[0].name = "flex";
  seq[0].activation = {{"bi", 0.05}};
  seq[1].name = "extend";
  seq[1].activation = {{"tr", 0.05}};
  const ScenarioSummary s = run_scenarios(standin(), {{"bi", 0.1}, {"tr", 0.1}}, seq, standin_options());
  ASSERT_TRUE(s.converged) << s.report();
  ASSERT_EQ(s.scenarios.size(), 5u);
  EXPECT_GT(s.scenarios[3].delta_theta_deg, 0.5);    // biceps on: flexion
  EXPECT_LT(s.scenarios[4].delta_theta_deg, -0.5);   // biceps off, triceps on: extension
  double sum = 0.0;
  for (const auto& r : s.scenarios) sum += r.delta_theta_deg;
  EXPECT_NEAR(sum, s.scenarios.back().theta_deg - 62.1, 1e-9);
  EXPECT_GT(s.scenarios[3].step.force_N.at("bi"), s.scenarios[2].step.force_N.at("bi"));
}
