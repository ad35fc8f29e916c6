// The whole protocol LS-1 … LS-7 on the coarse arm at the paper's optimal design (Table 6:
// an 0.41137, bi 0.1574, ba 0.35413, br 0.19412, tr 0.4252): every step converges, the range of
// motion lies between 40° and 150° (issue goal), the physiology has the right signs (gravity
// extends with the humerus vertical, extensors extend, flexors flex, the stretched antagonist
// pulls harder), switching the extensors off returns to the LS-3 state (the law has a
// potential; LS-5 follows its path from LS-4 here, which is what lets the protocol start LS-5
// from LS-3's state by default, ProtocolOptions::ls5_from_ls3), the bones are not penetrated by more than 0.2 mm, and LS-7 is eqs. 11–12 of the
// paper applied to the step angles. About 100 s beside the rest of the suite on two cores (label
// slow).
#include <gtest/gtest.h>

#include <random>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/protocol.hpp"
#include "fe_backend/fe/assembly.hpp"

using namespace prestretch::arm;

namespace {
// The paper's optimal design (Table 6).
const Prestretch kPaperOptimum = {{"an", 0.41137}, {"bi", 0.1574}, {"ba", 0.35413}, {"br", 0.19412},
                                  {"tr", 0.4252}};
}  // namespace

TEST(ArmCoarseProtocol, PaperOptimumGivesAPlausibleRangeOfMotion) {
  const ArmModel model = build_arm(ArmOptions{});
  ASSERT_LE(model.mesh.num_tets(), 8000);   // the coarse level
  const Prestretch& optimum = kPaperOptimum;
  ProtocolOptions options;
  options.ls5_from_ls3 = false;
  const ProtocolSummary s = run_protocol(model, optimum, options);
  ASSERT_TRUE(s.converged) << s.failed_step << ": " << s.message;
  ASSERT_EQ(s.steps.size(), 6u);
  const auto& ls3 = s.steps[2];
  const auto& ls4 = s.steps[3];
  const auto& ls5 = s.steps[4];
  const auto& ls6 = s.steps[5];

  EXPECT_NEAR(s.steps[1].theta_deg, model.theta_ini_deg, 1e-9);   // LS-2 holds Θ_ini
  EXPECT_LT(s.theta_ls3, model.theta_ini_deg - 5.0);              // gravity extends
  EXPECT_LT(s.theta_ex, s.theta_ls3 - 5.0);                       // extensors extend
  EXPECT_NEAR(ls5.theta_deg, s.theta_ls3, 0.05);                  // extensors off: back to LS-3
  EXPECT_TRUE(ls5.started_from.empty());
  EXPECT_GT(ls5.newton_iterations, 20);                           // it followed the path
  EXPECT_GT(s.theta_fl, ls5.theta_deg + 5.0);                     // flexors flex
  // The triceps, stretched by the flexion, carries more (passive) force than at LS-3; the
  // active triceps of LS-4 carries far more than either.
  EXPECT_GT(ls6.force_N.at("tr"), ls3.force_N.at("tr"));
  EXPECT_GT(ls4.force_N.at("tr"), 5.0 * ls6.force_N.at("tr"));
  for (const StepRecord& r : s.steps) EXPECT_LT(r.max_penetration_mm, 0.2) << r.name;

  // LS-7, eqs. 11–12: rotations from Θ_ini.
  EXPECT_NEAR(s.flexion, s.theta_fl - model.theta_ini_deg, 1e-12);
  EXPECT_NEAR(s.extension, model.theta_ini_deg - s.theta_ex, 1e-12);
  EXPECT_NEAR(s.rom, s.flexion + s.extension, 1e-12);
  EXPECT_NEAR(s.r, s.flexion / s.rom, 1e-12);
  EXPECT_GT(s.rom, 40.0);
  EXPECT_LT(s.rom, 150.0);
  EXPECT_GT(s.r, 0.0);
  EXPECT_LT(s.r, 1.0);
  EXPECT_GT(s.elbow_moment_Nmm, 0.0);
}

// Mesh sequencing onto the same mesh: each step starts from the coarse run's equilibrium of that
// step (the change over the step added to this run's previous state), which is then already this
// mesh's equilibrium: no step needs a Newton iteration, none falls back to its path, and the
// angles are those of the path-following run reported with it.
TEST(ArmCoarseProtocol, SequencingOntoTheSameMeshStartsEachStepInEquilibrium) {
  const ArmModel model = build_arm(ArmOptions{});
  const Prestretch& optimum = kPaperOptimum;
  const ProtocolSummary s = run_protocol_sequenced(model, model, optimum);
  ASSERT_TRUE(s.coarse.used);
  ASSERT_TRUE(s.coarse.converged) << s.coarse.message;
  ASSERT_TRUE(s.converged) << s.failed_step << ": " << s.message;
  ASSERT_EQ(s.steps.size(), 6u);
  for (int k : {0, 1, 2, 3, 5}) {
    EXPECT_EQ(s.steps[k].started_from, "the coarse mesh's equilibrium") << s.steps[k].name;
    EXPECT_EQ(s.steps[k].newton_iterations, 0) << s.steps[k].name;
  }
  EXPECT_EQ(s.steps[4].started_from, "LS-3");
  EXPECT_GT(s.coarse.newton_iterations, 100);
  EXPECT_NEAR(s.theta_ex, s.coarse.theta_ex, 1e-9);
  EXPECT_NEAR(s.theta_fl, s.coarse.theta_fl, 1e-9);
  EXPECT_NEAR(s.r, s.coarse.r, 1e-9);
  EXPECT_GE(s.wall_seconds, s.coarse.wall_seconds);
  const auto j = s.to_json();
  EXPECT_NEAR(j.at("sequenced_from").at("r").get<double>(), s.coarse.r, 1e-15);
  EXPECT_NE(s.report().find("mesh sequencing: the coarse mesh"), std::string::npos);
}

// The assembled tangent of the whole coarse arm (following frames, bands, the hinge, muscle and
// bone contact, the defaults) against central differences of its residual, at the equilibria of
// LS-1 (free hinge, moment mode) and LS-2 (angle mode), along random directions of the
// displacement unknowns and along θ alone. Measured 2026-12-21: relative errors 1e-9–2e-7 at
// h = 1e-6; at h = 1e-4 a few equations straddle a kink of the contact onset or the law (1e-4–1e-3).
TEST(ArmCoarseProtocol, AssembledTangentMatchesResidualDifferencesAtTheEquilibria) {
  const ArmModel model = build_arm(ArmOptions{});
  ArmSimulation sim(model, kPaperOptimum, ProtocolOptions{});
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto check = [&](const char* label, bool theta_free) {
    SCOPED_TRACE(label);
    const prestretch::fe::State& state = sim.state();
    const prestretch::fe::Assembler as(sim.problem(), &state.displacement);
    ASSERT_GT(as.following_nodes(), 0);
    const Eigen::VectorXd z = as.unknowns(state.displacement, state.hinge_angle);
    prestretch::fe::UpperMatrix K = as.pattern();
    ASSERT_TRUE(as.tangent(z, state.loads, K));
    const int n = as.num_equations(), t = as.theta_equation();
    ASSERT_GE(t, 0);
    for (bool theta_alone : {false, true}) {
      if (theta_alone && !theta_free) continue;   // angle mode: θ prescribed, its column decoupled
      Eigen::VectorXd v = Eigen::VectorXd::Zero(n);
      if (theta_alone) v[t] = 1e-3;
      else
        for (int i = 0; i < n; ++i) v[i] = i == t ? 0.0 : normal(rng);
      Eigen::VectorXd Kv(n), Rp, Rm;
      K.multiply(v.data(), Kv.data());
      const double h = 1e-6;
      ASSERT_TRUE(as.residual(z + h * v, state.loads, Rp));
      ASSERT_TRUE(as.residual(z - h * v, state.loads, Rm));
      const Eigen::VectorXd fd = (Rp - Rm) / (2.0 * h);
      EXPECT_LT((fd - Kv).cwiseAbs().maxCoeff(), 1e-5 * Kv.cwiseAbs().maxCoeff()) << (theta_alone ? "θ" : "u");
    }
  };
  ASSERT_TRUE(sim.prestretch_step().converged);
  check("after LS-1", true);
  ASSERT_TRUE(sim.angle_step("LS-2", model.theta_ini_deg).converged);
  check("after LS-2", false);
}

// LS-1 and LS-2 at the paper's optimum with and without the energy line search
// (fe::SolverOptions::energy_line_search). The slack brachioradialis (0.5 N) sways by a
// millimetre per Newton step near each equilibrium, back and forth (docs/fe.md §4); scaled to the
// energy's minimum along the step it does not, and the same equilibria take fewer iterations.
// Both without the following frames past the elbow, which let that belly turn with the forearm
// in the unknowns and so take away most of the sway here (with them LS-1 and LS-2 take 50 Newton
// iterations without the search and 51 with it, docs/arm.md "Following frames past the elbow").
TEST(ArmCoarseProtocol, EnergyLineSearchReachesTheSameEquilibriaInFewerIterations) {
  const ArmModel model = build_arm(ArmOptions{});
  ProtocolOptions plain_options;
  plain_options.solver.energy_line_search = 0.0;
  plain_options.follow_past_elbow_mm = 0.0;
  ProtocolOptions searched_options;
  searched_options.solver.energy_line_search = 0.25;
  searched_options.follow_past_elbow_mm = 0.0;
  ArmSimulation plain(model, kPaperOptimum, plain_options), searched(model, kPaperOptimum, searched_options);
  const StepRecord p1 = plain.prestretch_step(), s1 = searched.prestretch_step();
  ASSERT_TRUE(p1.converged && s1.converged);
  const StepRecord p2 = plain.angle_step("LS-2", model.theta_ini_deg);
  const StepRecord s2 = searched.angle_step("LS-2", model.theta_ini_deg);
  ASSERT_TRUE(p2.converged && s2.converged);
  EXPECT_NEAR(s1.theta_deg, p1.theta_deg, 0.01);
  EXPECT_NEAR(s2.hinge_moment_Nmm, p2.hinge_moment_Nmm, 0.005 * std::abs(p2.hinge_moment_Nmm));
  EXPECT_LT(s1.newton_iterations + s2.newton_iterations, p1.newton_iterations + p2.newton_iterations);
  std::printf("LS-1 %d and LS-2 %d Newton iterations with the energy line search, %d and %d without; "
              "theta_ls1 %.3f / %.3f deg, M_E %.2f / %.2f N mm\n",
              s1.newton_iterations, s2.newton_iterations, p1.newton_iterations, p2.newton_iterations,
              s1.theta_deg, p1.theta_deg, s2.hinge_moment_Nmm, p2.hinge_moment_Nmm);
}

// A design point started from a neighbouring point's step equilibria (run_protocol_from): the
// paper's optimum from the point whose biceps pre-stretch is 0.05 higher. Each step then starts
// near this point's equilibrium and converges from there, and the protocol reaches the
// equilibria the path reaches, against run_protocol of the same point. Measured 2026-12-22: 65
// Newton iterations against 384 (69 against 431 before the moment lever), the angles the same to
// 0.001°. About 60 s (label slow).
TEST(ArmCoarseProtocol, StartsFromANeighbouringDesignPointReachTheEquilibriaOfThePath) {
  const ArmModel model = build_arm(ArmOptions{});
  Prestretch neighbour = kPaperOptimum;
  neighbour["bi"] += 0.05;
  StepStates neighbour_ends;
  const ProtocolSummary n = run_protocol(model, neighbour, ProtocolOptions{}, "", &neighbour_ends);
  ASSERT_TRUE(n.converged) << n.failed_step << ": " << n.message;
  ASSERT_EQ(neighbour_ends.size(), 6u);
  const ProtocolSummary path = run_protocol(model, kPaperOptimum);
  ASSERT_TRUE(path.converged) << path.failed_step << ": " << path.message;
  const ProtocolSummary warm = run_protocol_from(model, kPaperOptimum, neighbour_ends);
  ASSERT_TRUE(warm.converged) << warm.failed_step << ": " << warm.message;
  ASSERT_EQ(warm.steps.size(), 6u);
  for (int k : {0, 1, 2, 3, 5})
    EXPECT_EQ(warm.steps[k].started_from, "the neighbouring design point's equilibrium") << warm.steps[k].name;
  EXPECT_EQ(warm.steps[4].started_from, "LS-3");
  EXPECT_GT(std::abs(n.theta_fl - path.theta_fl), 1.0);   // the neighbour is another point
  EXPECT_NEAR(warm.theta_ls1, path.theta_ls1, 0.01);
  EXPECT_NEAR(warm.elbow_moment_Nmm, path.elbow_moment_Nmm, 0.005 * path.elbow_moment_Nmm);
  EXPECT_NEAR(warm.theta_ls3, path.theta_ls3, 0.01);
  EXPECT_NEAR(warm.theta_ex, path.theta_ex, 0.01);
  EXPECT_NEAR(warm.theta_fl, path.theta_fl, 0.01);
  EXPECT_NEAR(warm.r, path.r, 1e-4);
  EXPECT_LT(3 * warm.newton_iterations(), path.newton_iterations());
  std::printf("from the neighbour: %d Newton iterations, r %.4f; along the path: %d, r %.4f\n", warm.newton_iterations(),
              warm.r, path.newton_iterations(), path.r);

  // From its own step states every step starts in equilibrium, up to the release of LS-6's held
  // hinge (0.068 N·mm in the moment equation: 3 Newton iterations before the moment lever of
  // 2026-12-22, within the tolerance since).
  const ProtocolSummary again = run_protocol_from(model, neighbour, neighbour_ends);
  ASSERT_TRUE(again.converged) << again.failed_step << ": " << again.message;
  std::printf("from its own step states: %d Newton iterations\n", again.newton_iterations());
  EXPECT_LE(again.newton_iterations(), 10);
  EXPECT_NEAR(again.r, n.r, 1e-5);

  // Step states that are not those of a converged protocol on this mesh: an error before any solve.
  const StepStates five(neighbour_ends.begin(), neighbour_ends.begin() + 5);
  EXPECT_THROW(run_protocol_from(model, kPaperOptimum, five), std::invalid_argument);
  StepStates other = neighbour_ends;
  other[2].state.displacement.resize(3, 10);
  EXPECT_THROW(run_protocol_from(model, kPaperOptimum, other), std::invalid_argument);
}
