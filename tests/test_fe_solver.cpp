// FE core assembly and solver: tangent against finite differences of the residual (nodal and
// patch volume averaging, rigid hinge included), threaded against one-thread assembly, the
// scatter tables against searched columns, patch test, rigid rotation, hinge lever against a
// hand calculation and against global moment balance, quadratic convergence of Newton, the
// pseudo-transient continuation, inexact Newton steps, the tangent predictor and following frames
// against Newton's equilibrium without them, the crawl and divergence tests, and a clean failure report for an
// impossible load.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <thread>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/mesh.hpp"
#include "fe_backend/fe/solver.hpp"

using namespace prestretch::fe;

namespace {

RegionSetup solid_region(const std::string& name = "solid") {
  RegionSetup r;
  r.name = name;
  r.material = MaterialParameters::muscle();
  r.fibre = Eigen::Vector3d(1.0, 0.3, 0.2);
  return r;
}

constexpr VolumeAveraging kBothAveragings[] = {VolumeAveraging::nodal, VolumeAveraging::patch};

// Moves interior nodes of a box mesh randomly so no element is a regular one.
void distort_interior(Mesh& mesh, double amount, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-amount, amount);
  const Eigen::Vector3d lo = mesh.nodes.rowwise().minCoeff(), hi = mesh.nodes.rowwise().maxCoeff();
  for (int a = 0; a < mesh.num_nodes(); ++a) {
    bool boundary = false;
    for (int c = 0; c < 3; ++c)
      boundary = boundary || std::abs(mesh.nodes(c, a) - lo[c]) < 1e-12 ||
                 std::abs(mesh.nodes(c, a) - hi[c]) < 1e-12;
    if (!boundary)
      for (int c = 0; c < 3; ++c) mesh.nodes(c, a) += u(rng);
  }
}

// Central finite differences of the residual, column by column.
Eigen::MatrixXd fd_tangent(const Assembler& as, const Eigen::VectorXd& z, const LoadValues& loads,
                           double h) {
  const int n = as.num_equations();
  Eigen::MatrixXd K(n, n);
  Eigen::VectorXd Rp, Rm;
  for (int j = 0; j < n; ++j) {
    Eigen::VectorXd zp = z, zm = z;
    zp[j] += h;
    zm[j] -= h;
    EXPECT_TRUE(as.residual(zp, loads, Rp));
    EXPECT_TRUE(as.residual(zm, loads, Rm));
    K.col(j) = (Rp - Rm) / (2 * h);
  }
  return K;
}

Problem hinged_bar_problem() {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(20, 4, 4), 4, 2, 2);
  distort_interior(p.mesh, 0.3, 7);
  RegionSetup r = solid_region();
  r.density = 1e-3;   // heavy, so that gravity terms are visible in the tangent
  p.regions = {r};
  DirichletCondition fix;
  fix.node_set = "xmin";
  fix.displacement = Eigen::Vector3d(0.3, -0.2, 0.1);
  p.dirichlet = {fix};
  RigidHinge h;
  h.node_set = "xmax";
  h.axis_point = Eigen::Vector3d(22, -3, 2);
  h.axis_direction = Eigen::Vector3d(0.1, 0.2, 1.0);
  h.mass = 1e-3;
  h.centre_of_mass = Eigen::Vector3d(40, 0, 2);
  p.hinge = h;
  p.steps.push_back(LoadStep{});
  return p;
}

// One load step: a traction (MPa) on the face set "xmax" and a fibre load on region "solid".
void set_traction_step(Problem& p, const Eigen::Vector3d& traction, FibreLoad fibre, int increments) {
  Traction t;
  t.face_set = "xmax";
  t.traction = traction;
  p.tractions = {t};
  LoadStep step;
  step.traction_scale = 1.0;
  step.fibre["solid"] = fibre;
  step.increments = increments;
  p.steps = {step};
}

// A pre-stretched, activated bar with oblique fibres, bent by an end traction in 10 increments.
Problem bent_activated_bar() {
  Problem p = hinged_bar_problem();
  p.hinge.reset();
  set_traction_step(p, Eigen::Vector3d(0.0, 0.001, 0.0), FibreLoad{0.1, 0.3}, 10);
  return p;
}

LoadValues active_loads(const Problem& p, HingeMode mode) {
  LoadValues loads;
  loads.fibre.assign(p.mesh.region_names.size(), FibreLoad{0.15, 0.6});
  loads.gravity = Eigen::Vector3d(0, -9810, 300);
  loads.displacement_scale = 1.0;
  loads.hinge_mode = mode;
  loads.hinge_moment = 50.0;
  loads.hinge_angle = 0.1;
  return loads;
}

// The hinged bar on an nx × ny × nz box mesh, interior nodes moved by up to `distortion`.
Problem refined_hinged_bar(VolumeAveraging averaging, int nx, int ny, int nz, double distortion,
                           unsigned seed) {
  Problem p = hinged_bar_problem();
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(20, 4, 4), nx, ny, nz);
  distort_interior(p.mesh, distortion, seed);
  p.volume_averaging = averaging;
  return p;
}

// A random state of the hinged bar: every unknown uniform in ±amplitude, then θ.
Eigen::VectorXd random_state(const Assembler& as, double amplitude, double theta, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  Eigen::VectorXd z(as.num_equations());
  for (int i = 0; i < z.size(); ++i) z[i] = u(rng);
  z[as.theta_equation()] = theta;
  return z;
}

}  // namespace

TEST(FeAssembly, TangentMatchesFiniteDifferencesWithHingeAndAveragedVolumes) {
  long stored[2] = {0, 0};
  for (VolumeAveraging averaging : kBothAveragings) {
    SCOPED_TRACE(to_string(averaging));
    Problem p = hinged_bar_problem();
    p.volume_averaging = averaging;
    const Assembler as(p);
    ASSERT_GT(as.theta_equation(), 0);
    std::mt19937_64 rng(3);
    const Eigen::VectorXd z = random_state(as, 0.15, 0.12, rng);
    const LoadValues loads = active_loads(p, HingeMode::moment);

    UpperMatrix K = as.pattern();
    ASSERT_TRUE(as.tangent(z, loads, K));
    const Eigen::MatrixXd Ka = K.dense();
    const Eigen::MatrixXd Kfd = fd_tangent(as, z, loads, 1e-6);
    const double scale = Kfd.cwiseAbs().maxCoeff();
    EXPECT_LT((Ka - Kfd).cwiseAbs().maxCoeff(), 1e-6 * scale);
    // The θ row/column specifically (chain rule incl. d²x/dθ² and the hinge weight).
    const int t = as.theta_equation();
    EXPECT_LT((Ka.col(t) - Kfd.col(t)).cwiseAbs().maxCoeff(),
              1e-6 * std::max(1.0, Kfd.col(t).cwiseAbs().maxCoeff()));
    // Every non-zero of the FD tangent lies in the stored pattern (the group stencil).
    for (int j = 0; j < Kfd.cols(); ++j)
      for (int i = 0; i <= j; ++i)
        if (std::abs(Kfd(i, j)) > 1e-7 * scale) EXPECT_GE(K.find(i, j), 0) << i << "," << j;
    stored[averaging == VolumeAveraging::patch] = K.nonzeros();
  }
  // The patch stencil is the smaller one.
  EXPECT_LT(stored[1], stored[0]);
}

TEST(FeAssembly, TangentMatchesFiniteDifferencesInAngleMode) {
  const Problem p = hinged_bar_problem();
  const Assembler as(p);
  std::mt19937_64 rng(5);
  const LoadValues loads = active_loads(p, HingeMode::angle);
  const Eigen::VectorXd z = random_state(as, 0.1, loads.hinge_angle, rng);
  UpperMatrix K = as.pattern();
  ASSERT_TRUE(as.tangent(z, loads, K));
  const Eigen::MatrixXd Ka = K.dense();
  const Eigen::MatrixXd Kfd = fd_tangent(as, z, loads, 1e-6);
  const int t = as.theta_equation();
  // Free block identical; θ decoupled (its residual is identically zero in angle mode).
  const int n = t;
  EXPECT_LT((Ka.topLeftCorner(n, n) - Kfd.topLeftCorner(n, n)).cwiseAbs().maxCoeff(),
            1e-6 * Kfd.cwiseAbs().maxCoeff());
  EXPECT_EQ(Ka.col(t).head(n).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_GT(Ka(t, t), 0.0);
}

// Following frames (RigidHinge::follow_length): the nodes within 12 mm of the carried end of the
// 20 mm bar are solved for in frames turned by w θ. The tangent of that change of variables
// (Jᵀ K J and the second derivatives of x against the residual) against finite differences of its
// residual, in both hinge modes and both volume averagings; every non-zero in the pattern; and the
// unknowns of a displacement field give that field back.
TEST(FeAssembly, FollowingFramesTangentMatchesFiniteDifferences) {
  for (VolumeAveraging averaging : kBothAveragings)
    for (HingeMode mode : {HingeMode::moment, HingeMode::angle}) {
      SCOPED_TRACE(std::string(to_string(averaging)) + (mode == HingeMode::moment ? " moment" : " angle"));
      Problem p = hinged_bar_problem();
      p.volume_averaging = averaging;
      p.hinge->follow_length = 12.0;
      const Assembler as(p);
      // The carried end is x = 20; nodes at x = 15 and 10 follow (w = 1 − d/12 from their
      // distance along the edges), those at x <= 5 do not, nor the fixed ones.
      ASSERT_GT(as.following_nodes(), 0);
      for (int a = 0; a < p.mesh.num_nodes(); ++a) {
        const double X = p.mesh.nodes(0, a), w = as.follow_weight(a);
        if (X > 19.999 || X < 6.0) EXPECT_EQ(w, 0.0) << "node " << a << " at x = " << X;
        if (X > 14.0 && X < 16.0) EXPECT_GT(w, 0.4) << "node " << a;
        EXPECT_GE(w, 0.0);
        EXPECT_LT(w, 1.0);
      }
      std::mt19937_64 rng(11);
      const LoadValues loads = active_loads(p, mode);
      const Eigen::VectorXd z =
          random_state(as, 0.15, mode == HingeMode::moment ? 0.35 : loads.hinge_angle, rng);
      UpperMatrix K = as.pattern();
      ASSERT_TRUE(as.tangent(z, loads, K));
      const Eigen::MatrixXd Ka = K.dense();
      const Eigen::MatrixXd Kfd = fd_tangent(as, z, loads, 1e-6);
      const double scale = Kfd.cwiseAbs().maxCoeff();
      const int t = as.theta_equation();
      if (mode == HingeMode::moment) {
        EXPECT_LT((Ka - Kfd).cwiseAbs().maxCoeff(), 1e-6 * scale);
        EXPECT_LT((Ka.col(t) - Kfd.col(t)).cwiseAbs().maxCoeff(),
                  1e-6 * std::max(1.0, Kfd.col(t).cwiseAbs().maxCoeff()));
      } else {
        EXPECT_LT((Ka.topLeftCorner(t, t) - Kfd.topLeftCorner(t, t)).cwiseAbs().maxCoeff(), 1e-6 * scale);
      }
      for (int j = 0; j < Kfd.cols(); ++j)
        for (int i = 0; i <= j; ++i)
          if (std::abs(Kfd(i, j)) > 1e-7 * scale) EXPECT_GE(K.find(i, j), 0) << i << "," << j;
      // positions ∘ unknowns is the identity on the free nodes.
      Eigen::Matrix3Xd x;
      as.positions(z, loads, x);
      const Eigen::Matrix3Xd u = x - p.mesh.nodes;
      const Eigen::VectorXd z_back = as.unknowns(u, as.theta(z));
      EXPECT_LT((z_back - z).cwiseAbs().maxCoeff(), 1e-12);
    }
}

// Following weights given per node (RigidHinge::follow_weights), alone and with follow_length:
// each free node follows with the larger of the two weights, fixed and carried nodes with none;
// the tangent of that change of variables against finite differences of its residual in moment
// mode, and positions ∘ unknowns the identity. Bad weights are refused before any assembly.
TEST(FeAssembly, GivenFollowWeightsTakeTheLargerWeightAndAnExactTangent) {
  for (double length : {0.0, 12.0}) {
    SCOPED_TRACE("follow_length " + std::to_string(length));
    Problem p = hinged_bar_problem();
    p.hinge->follow_length = length;
    p.hinge->follow_weights.assign(p.mesh.num_nodes(), 0.0);
    for (int a = 0; a < p.mesh.num_nodes(); ++a)
      p.hinge->follow_weights[a] = std::clamp((p.mesh.nodes(0, a) - 4.0) / 12.0, 0.0, 1.0);
    const Assembler as(p);
    Problem edge_only = p;
    edge_only.hinge->follow_weights.clear();
    const Assembler by_length(edge_only);
    ASSERT_GT(as.following_nodes(), by_length.following_nodes());
    for (int a = 0; a < p.mesh.num_nodes(); ++a) {
      const double X = p.mesh.nodes(0, a), w = as.follow_weight(a);
      if (X > 19.999 || X < 1e-9) {
        EXPECT_EQ(w, 0.0) << "carried or fixed node " << a;
        continue;
      }
      EXPECT_DOUBLE_EQ(w, std::max(p.hinge->follow_weights[a], by_length.follow_weight(a))) << "node " << a;
    }
    std::mt19937_64 rng(17);
    const LoadValues loads = active_loads(p, HingeMode::moment);
    const Eigen::VectorXd z = random_state(as, 0.15, 0.35, rng);
    UpperMatrix K = as.pattern();
    ASSERT_TRUE(as.tangent(z, loads, K));
    const Eigen::MatrixXd Ka = K.dense(), Kfd = fd_tangent(as, z, loads, 1e-6);
    EXPECT_LT((Ka - Kfd).cwiseAbs().maxCoeff(), 1e-6 * Kfd.cwiseAbs().maxCoeff());
    Eigen::Matrix3Xd x;
    as.positions(z, loads, x);
    EXPECT_LT((as.unknowns(x - p.mesh.nodes, as.theta(z)) - z).cwiseAbs().maxCoeff(), 1e-12);
  }
  // The message of setting up an assembler for p ("" if none).
  auto refusal = [](const Problem& p) -> std::string {
    try {
      const Assembler as(p);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  Problem p = hinged_bar_problem();
  p.hinge->follow_weights.assign(3, 0.5);
  EXPECT_NE(refusal(p).find("follow_weights has 3 entries"), std::string::npos) << refusal(p);
  p.hinge->follow_weights.assign(p.mesh.num_nodes(), 0.5);
  p.hinge->follow_weights[7] = 1.5;
  EXPECT_NE(refusal(p).find("follow_weights of node 7"), std::string::npos) << refusal(p);
}

TEST(FeAssembly, ThreadedAssemblyMatchesOneThread) {
  // The hinged bar refined to 12,000 tets (enough for three threads' slices): residual and
  // tangent of a random state assembled by 1 and by 3 threads agree to rounding.
  for (VolumeAveraging averaging : kBothAveragings) {
    SCOPED_TRACE(to_string(averaging));
    const Problem p = refined_hinged_bar(averaging, 20, 10, 10, 0.05, 5);
    ASSERT_GE(p.mesh.num_tets(), 12000);
    Assembler serial(p), threaded(p);
    threaded.set_threads(3);
    EXPECT_EQ(threaded.threads(), 3);
    serial.set_threads(0);   // one per core this process may use: at least one, at most all
    EXPECT_GE(serial.threads(), 1);
    EXPECT_LE(serial.threads(), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
    serial.set_threads(1);
    std::mt19937_64 rng(9);
    const Eigen::VectorXd z = random_state(serial, 0.02, 0.05, rng);
    const LoadValues loads = active_loads(p, HingeMode::moment);
    Eigen::VectorXd R1, R3;
    ASSERT_TRUE(serial.residual(z, loads, R1));
    ASSERT_TRUE(threaded.residual(z, loads, R3));
    EXPECT_LT((R1 - R3).cwiseAbs().maxCoeff(), 1e-12 * R1.cwiseAbs().maxCoeff());
    UpperMatrix K1 = serial.pattern(), K3 = threaded.pattern();
    ASSERT_TRUE(serial.tangent(z, loads, K1));
    ASSERT_TRUE(threaded.tangent(z, loads, K3));
    double largest = 0.0, difference = 0.0;
    for (std::size_t q = 0; q < K1.values.size(); ++q) {
      largest = std::max(largest, std::abs(K1.values[q]));
      difference = std::max(difference, std::abs(K1.values[q] - K3.values[q]));
    }
    EXPECT_GT(largest, 0.0);
    EXPECT_LT(difference, 1e-12 * largest);
  }
}

TEST(FeAssembly, ScatterTablesGiveTheSearchedTangent) {
  // The tangent scattered through the tables built with the pattern is the tangent whose every
  // entry is found by searching its column, bit for bit: with carried nodes (searched), a
  // partly fixed node set (entries not stored) and both volume averagings. The product of the
  // upper-triangle matrix with a vector matches the dense symmetric one.
  for (VolumeAveraging averaging : kBothAveragings) {
    SCOPED_TRACE(to_string(averaging));
    Problem p = refined_hinged_bar(averaging, 8, 3, 3, 0.2, 3);
    std::vector<int>& sliding = p.mesh.node_sets["slide"];   // ymin away from both ends
    for (int a : p.mesh.node_set("ymin"))
      if (p.mesh.nodes(0, a) > 1.0 && p.mesh.nodes(0, a) < 19.0) sliding.push_back(a);
    ASSERT_FALSE(sliding.empty());
    DirichletCondition slide;
    slide.node_set = "slide";
    slide.fixed = {false, true, false};
    p.dirichlet.push_back(slide);
    Assembler tables(p), searched(p);
    searched.set_scatter_tables(false);
    ASSERT_TRUE(tables.scatter_tables());
    ASSERT_FALSE(searched.scatter_tables());
    std::mt19937_64 rng(21);
    const Eigen::VectorXd z = random_state(tables, 0.05, 0.04, rng);
    const LoadValues loads = active_loads(p, HingeMode::moment);
    UpperMatrix Kt = tables.pattern(), Ks = searched.pattern();
    ASSERT_TRUE(tables.tangent(z, loads, Kt));
    ASSERT_TRUE(searched.tangent(z, loads, Ks));
    int differing = 0, nonzero = 0;
    for (std::size_t q = 0; q < Kt.values.size(); ++q) {
      differing += Kt.values[q] != Ks.values[q];
      nonzero += Ks.values[q] != 0.0;
    }
    EXPECT_EQ(differing, 0);
    EXPECT_GT(nonzero, static_cast<int>(Kt.values.size()) / 2);
    const Eigen::VectorXd x = random_state(tables, 1.0, 1.0, rng);
    Eigen::VectorXd y(x.size());
    Kt.multiply(x.data(), y.data());
    const Eigen::VectorXd dense = Kt.dense() * x;
    EXPECT_LT((y - dense).cwiseAbs().maxCoeff(), 1e-12 * dense.cwiseAbs().maxCoeff());
  }
}

TEST(FeAssembly, RigidRotationGivesZeroResidual) {
  for (VolumeAveraging averaging : kBothAveragings) {
    SCOPED_TRACE(to_string(averaging));
    Problem p;
    p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 6, 5), 3, 2, 2);
    distort_interior(p.mesh, 0.4, 11);
    p.volume_averaging = averaging;
    p.regions = {solid_region()};
    p.steps.push_back(LoadStep{});
    const Assembler as(p);
    const Eigen::Matrix3d R = rotation(Eigen::Vector3d(1, 2, 3).normalized(), 0.9);
    const Eigen::Vector3d shift(3, -1, 2);
    Eigen::Matrix3Xd u = p.mesh.nodes;
    for (int a = 0; a < p.mesh.num_nodes(); ++a)
      u.col(a) = R * p.mesh.nodes.col(a) + shift - p.mesh.nodes.col(a);
    LoadValues loads;
    loads.fibre.assign(1, FibreLoad{0.0, 0.0});
    Eigen::VectorXd Rv;
    ASSERT_TRUE(as.residual(as.unknowns(u, 0.0), loads, Rv));
    // Compare with the internal force of a 1% stretch of the same mesh: a rotation gives nothing.
    Eigen::Matrix3Xd u2 = 0.01 * p.mesh.nodes;
    Eigen::VectorXd R2;
    ASSERT_TRUE(as.residual(as.unknowns(u2, 0.0), loads, R2));
    EXPECT_LT(Rv.cwiseAbs().maxCoeff(), 1e-12 * R2.cwiseAbs().maxCoeff());
  }
}

// Linear displacement on the boundary of a distorted box -> the solver finds the homogeneous
// deformation inside: F equals the prescribed gradient in every element.
TEST(FeSolver, PatchTestHomogeneousDeformation) {
  for (VolumeAveraging averaging : kBothAveragings) {
    SCOPED_TRACE(to_string(averaging));
    Problem p;
    p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(8, 6, 5), 4, 3, 3);
    distort_interior(p.mesh, 0.35, 21);
    p.volume_averaging = averaging;
    RegionSetup r = solid_region();
    p.regions = {r};
    Eigen::Matrix3d Fp;
    Fp << 1.08, 0.05, -0.02, 0.03, 0.97, 0.04, -0.01, 0.02, 0.99;
    // Every boundary node gets its own node set with u = (F − I) X.
    const Eigen::Vector3d lo = p.mesh.nodes.rowwise().minCoeff(), hi = p.mesh.nodes.rowwise().maxCoeff();
    for (int a = 0; a < p.mesh.num_nodes(); ++a) {
      const Eigen::Vector3d X = p.mesh.nodes.col(a);
      if (((X - lo).cwiseAbs().minCoeff() < 1e-12) || ((X - hi).cwiseAbs().minCoeff() < 1e-12)) {
        const std::string name = "b" + std::to_string(a);
        p.mesh.node_sets[name] = {a};
        DirichletCondition d;
        d.node_set = name;
        d.displacement = (Fp - Eigen::Matrix3d::Identity()) * X;
        p.dirichlet.push_back(d);
      }
    }
    LoadStep step;
    step.displacement_scale = 1.0;
    step.fibre["solid"] = FibreLoad{0.1, 0.5};
    step.increments = 2;
    p.steps = {step};
    SolverOptions options;
    options.residual_tolerance = 1e-12;
    State state;
    const SolveSummary summary = solve(p, options, &state);
    ASSERT_TRUE(summary.converged) << summary.report();
    const Assembler as(p);
    double worst = 0.0;
    for (int e = 0; e < p.mesh.num_tets(); ++e) {
      Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
      for (int i = 0; i < 4; ++i) {
        const int a = p.mesh.tets[e][i];
        F += (p.mesh.nodes.col(a) + state.displacement.col(a)) * as.shape_gradients(e).row(i);
      }
      worst = std::max(worst, (F - Fp).cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst, 1e-10);
  }
}

// A rigid lever (every node carried) loaded by a dead end force P downwards: the moment that
// holds it at θ is M = P L cos θ (hand calculation), and with M applied the hinge settles at
// θ = acos(M / (P L)).
TEST(FeSolver, RigidLeverMomentMatchesHandCalculation) {
  Problem p;
  const double L = 50.0, h = 4.0, P = 2.0;
  p.mesh = box_mesh(Eigen::Vector3d(0, -h / 2, -h / 2), Eigen::Vector3d(L, h / 2, h / 2), 5, 1, 1);
  p.regions = {solid_region()};
  std::vector<int> all(p.mesh.num_nodes());
  for (int a = 0; a < p.mesh.num_nodes(); ++a) all[a] = a;
  p.mesh.node_sets["all"] = all;
  RigidHinge hinge;
  hinge.node_set = "all";
  hinge.axis_point = Eigen::Vector3d::Zero();
  hinge.axis_direction = Eigen::Vector3d::UnitZ();
  p.hinge = hinge;
  Traction t;
  t.face_set = "xmax";
  t.traction = Eigen::Vector3d(0, -P / (h * h), 0);
  p.tractions = {t};
  const double theta = 0.5;
  LoadStep hold;
  hold.traction_scale = 1.0;
  hold.hinge_angle = theta;
  hold.increments = 1;
  p.steps = {hold};
  const SolveSummary s1 = solve(p, SolverOptions{});
  ASSERT_TRUE(s1.converged) << s1.report();
  EXPECT_NEAR(s1.steps[0].hinge_moment, P * L * std::cos(theta), 1e-9 * P * L);

  // Then switch to moment mode: the moment ramps from the holding moment to M. The tangent
  // dR/dθ = −P L sin θ is negative here, so this also exercises the indefinite fallback.
  const double M = 0.6 * P * L;
  LoadStep apply;
  apply.hinge_moment = M;
  apply.increments = 2;
  p.steps = {hold, apply};
  SolverOptions options;
  options.residual_tolerance = 1e-12;
  const SolveSummary s2 = solve(p, options);
  ASSERT_TRUE(s2.converged) << s2.report();
  EXPECT_NEAR(s2.steps[1].hinge_angle, std::acos(0.6), 1e-9);
  EXPECT_NEAR(s2.steps[1].hinge_moment, M, 1e-12 * M);
  EXPECT_GT(s2.steps[1].fallback_factorizations, 0);
  EXPECT_EQ(s2.steps[1].limited_hinge_steps, 0);

  // The same turn (0.427 rad) in one increment with the hinge step bounded by 0.05 rad: every
  // Newton step but the last turns the lever by exactly the bound, so at least 8 are bounded, and
  // it ends at the same equilibrium.
  p.steps[1].increments = 1;
  SolverOptions bounded = options;
  bounded.max_hinge_step = 0.05;
  bounded.max_newton_iterations = 25;
  const SolveSummary sb = solve(p, bounded);
  ASSERT_TRUE(sb.converged) << sb.report();
  EXPECT_NEAR(sb.steps[1].hinge_angle, std::acos(0.6), 1e-9);
  EXPECT_GE(sb.steps[1].limited_hinge_steps, static_cast<int>((std::acos(0.6) - theta) / 0.05));
  EXPECT_GT(sb.steps[1].newton_iterations, sb.steps[1].limited_hinge_steps);
  p.steps[1].increments = 2;

  // A turn budget of 0.03 rad per increment: the first increment turns as far as it must (its
  // turn is not known before it is solved), each later one is sized from the turn per load of the
  // one before. cos θ is smooth, so that secant estimate keeps every later turn within 25 % of the
  // budget; the equilibrium is the same, and the holding step (angle mode) is left alone.
  {
    SolverOptions budget = options;
    budget.max_turn_per_increment = 0.03;
    std::vector<double> angles;
    budget.after_increment = [&](const State& st, int step, int) {
      if (step == 1) angles.push_back(st.hinge_angle);
    };
    // The holding step turns 0.25 rad per increment in angle mode; a budget wrongly applied
    // there would split its second increment.
    Problem held_in_two = p;
    held_in_two.steps[0].increments = 2;
    const SolveSummary st = solve(held_in_two, budget);
    ASSERT_TRUE(st.converged) << st.report();
    EXPECT_NEAR(st.steps[1].hinge_angle, std::acos(0.6), 1e-9);
    EXPECT_EQ(st.steps[0].increments, 2);
    ASSERT_GE(angles.size(), 2u);
    const double first = angles[0] - theta;
    EXPECT_GT(first, 0.1);   // half the moment change: far more than the budget
    for (std::size_t i = 1; i < angles.size(); ++i)
      EXPECT_LE(angles[i] - angles[i - 1], 1.25 * 0.03) << "increment " << i + 1;
    EXPECT_GE(static_cast<int>(angles.size()), 1 + static_cast<int>((std::acos(0.6) - theta - first) / 0.03));
  }

  // A joint stop at θ_max = 0.3 (stiffness k) and a moment M' = 1.2 P L that the lever alone
  // cannot hold at any angle: the lever rests on the stop where P L cos θ + k (θ − 0.3) = M',
  // found here by bisection on [0.3, 0.5] (the left-hand side rises through M' there).
  const double k = 1000.0, stop = 0.3, M_stop = 1.2 * P * L;
  p.hinge->angle_max = stop;
  p.hinge->stop_stiffness = k;
  p.steps[1].hinge_moment = M_stop;
  auto balance = [&](double th) { return P * L * std::cos(th) + k * (th - stop) - M_stop; };
  double lo = stop, hi = 0.5;
  ASSERT_LT(balance(lo), 0.0);
  ASSERT_GT(balance(hi), 0.0);
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (balance(mid) > 0.0 ? hi : lo) = mid;
  }
  const SolveSummary s3 = solve(p, options);
  ASSERT_TRUE(s3.converged) << s3.report();
  EXPECT_NEAR(s3.steps[1].hinge_angle, lo, 1e-9);
}

// A deformable bar fixed at one end whose other end is carried by the hinge (a muscle inserting
// on a lever). With a moment applied, the whole assembly must be in moment equilibrium about the
// axis: M + Σ_fixed ((x_a − c) × r_a) · n = 0, r_a the support reactions; and the moment must be
// carried by the bar's axial force times its lever arm (the small-rotation hand estimate).
namespace {

// A 40 mm tendon bar fixed at x = 0 whose end x = 40 is carried by a hinge 15 mm above its axis.
Problem bar_on_a_lever() {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(40, 4, 4), 8, 2, 2);
  RegionSetup r = solid_region();
  r.fibre = Eigen::Vector3d::UnitX();
  r.material = MaterialParameters::tendon();
  p.regions = {r};
  DirichletCondition fix;
  fix.node_set = "xmin";
  p.dirichlet = {fix};
  RigidHinge hinge;
  hinge.node_set = "xmax";
  hinge.axis_point = Eigen::Vector3d(40, 2 + 15.0, 2);   // 15 mm lever arm above the bar axis
  hinge.axis_direction = Eigen::Vector3d::UnitZ();
  p.hinge = hinge;
  return p;
}

}  // namespace

TEST(FeSolver, HingeMomentBalancesSupportReactions) {
  Problem p = bar_on_a_lever();
  const RigidHinge hinge = *p.hinge;
  LoadStep step;
  step.hinge_moment = 30.0;   // N·mm; θ > 0 moves the insertion along +x: stretches the bar
  step.increments = 2;
  p.steps = {step};
  State state;
  const SolveSummary s = solve(p, SolverOptions{}, &state);
  ASSERT_TRUE(s.converged) << s.report();
  const Eigen::Vector3d reaction = s.steps[0].reaction_force.at("xmin");
  // Moment of the support reactions about the axis.
  const Assembler as(p);
  double support_moment = 0.0;
  Eigen::VectorXd z = as.unknowns(state.displacement, state.hinge_angle), R;
  LoadValues loads = state.loads;
  ResidualDetails details;
  ASSERT_TRUE(as.residual(z, loads, R, &details));
  for (int a : p.mesh.node_set("xmin")) {
    const Eigen::Vector3d x = p.mesh.nodes.col(a) + state.displacement.col(a);
    support_moment += (x - hinge.axis_point).cross(details.nodal_residual.col(a)).z();
  }
  EXPECT_NEAR(30.0 + support_moment, 0.0, 1e-6 * 30.0);
  // Lever: the bar pulls along −x with |F| ≈ M / 15 mm (small rotation, bar axis 15 mm below).
  EXPECT_NEAR(-reaction.x(), 30.0 / 15.0, 0.05 * 2.0);
  EXPECT_LT(std::abs(state.hinge_angle), 0.1);
}

namespace {

// The residual at a solve's end state: the largest nodal force (N) and the hinge's moment (N·mm).
std::pair<double, double> end_residuals(const Problem& p, const State& state) {
  const Assembler as(p);
  Eigen::VectorXd R;
  EXPECT_TRUE(as.residual(as.unknowns(state.displacement, state.hinge_angle), state.loads, R));
  const double moment = std::abs(R[as.theta_equation()]);
  R[as.theta_equation()] = 0.0;
  return {R.cwiseAbs().maxCoeff(), moment};
}

}  // namespace

// SolverOptions::moment_lever: the hinge's moment residual counts as its force at the lever arm.
// Newton then stops where the forces are within the tolerance and the moment within the tolerance
// times the lever, sooner than with the plain test (the steps are the same), at an angle within
// that moment over the hinge's condensed stiffness of the tight equilibrium.
TEST(FeSolver, MomentLeverWeighsTheHingeEquationAsAForce) {
  Problem p = bar_on_a_lever();
  LoadStep turn;
  turn.hinge_moment = 300.0;   // N·mm
  turn.increments = 2;
  p.steps = {turn};
  SolverOptions tight;
  tight.residual_tolerance = 0.0;
  tight.absolute_residual_tolerance = 1e-10;
  State reference;
  ASSERT_TRUE(solve(p, tight, &reference).converged);
  // The condensed stiffness dM/dθ from a second equilibrium 1 % further.
  Problem more = p;
  more.steps[0].hinge_moment = 303.0;
  State further;
  ASSERT_TRUE(solve(more, tight, &further).converged);
  const double stiffness = 3.0 / (further.hinge_angle - reference.hinge_angle);   // N·mm/rad
  ASSERT_GT(stiffness, 0.0);

  const double tolerance = 1e-3, lever = 15.0;   // N, mm (the bar's lever arm)
  SolverOptions plain = tight;
  plain.absolute_residual_tolerance = tolerance;
  SolverOptions levered = plain;
  levered.moment_lever = lever;
  State a, b;
  const SolveSummary sa = solve(p, plain, &a), sb = solve(p, levered, &b);
  ASSERT_TRUE(sa.converged) << sa.report();
  ASSERT_TRUE(sb.converged) << sb.report();
  const auto [force_a, moment_a] = end_residuals(p, a);
  const auto [force_b, moment_b] = end_residuals(p, b);
  EXPECT_LE(force_a, tolerance);
  EXPECT_LE(moment_a, tolerance);
  EXPECT_LE(force_b, tolerance);
  EXPECT_LE(moment_b, lever * tolerance);
  EXPECT_GT(moment_b, tolerance);   // where the plain test went on
  EXPECT_LT(sb.steps[0].newton_iterations, sa.steps[0].newton_iterations);
  EXPECT_LE(std::abs(b.hinge_angle - reference.hinge_angle), lever * tolerance / stiffness);

  levered.moment_lever = 0.0;
  EXPECT_THROW(solve(p, levered), std::invalid_argument);
}

// The bar on the hinge above, with the nodes within 25 mm of the insertion in following frames:
// the same equilibrium (a change of variables), here to 1e-8 mm, in moment mode and after a
// switch to angle mode.
TEST(FeSolver, FollowingFramesReachTheSameEquilibrium) {
  Problem p = bar_on_a_lever();
  LoadStep turn;
  turn.hinge_moment = 300.0;   // N·mm
  turn.increments = 2;
  LoadStep hold;
  hold.hinge_angle = -0.05;
  hold.increments = 2;
  p.steps = {turn, hold};
  SolverOptions options;
  options.residual_tolerance = 1e-12;
  options.absolute_residual_tolerance = 1e-11;
  State plain, following;
  const SolveSummary a = solve(p, options, &plain);
  ASSERT_TRUE(a.converged) << a.report();
  p.hinge->follow_length = 25.0;
  const int following_by_length = Assembler(p).following_nodes();
  ASSERT_GT(following_by_length, 0);
  const SolveSummary b = solve(p, options, &following);
  ASSERT_TRUE(b.converged) << b.report();
  EXPECT_GT(std::abs(a.steps[0].hinge_angle), 0.05);
  EXPECT_NEAR(b.steps[0].hinge_angle, a.steps[0].hinge_angle, 1e-10);
  EXPECT_NEAR(b.steps[1].hinge_moment, a.steps[1].hinge_moment, 1e-8 * std::abs(a.steps[1].hinge_moment));
  EXPECT_LT((following.displacement - plain.displacement).cwiseAbs().maxCoeff(), 1e-8);
  // With weights given per node as well (RigidHinge::follow_weights), every free node of the bar
  // following by a weight rising along it: the same equilibrium again.
  p.hinge->follow_weights.assign(p.mesh.num_nodes(), 0.0);
  const double x0 = p.mesh.nodes.row(0).minCoeff(), x1 = p.mesh.nodes.row(0).maxCoeff();
  for (int a = 0; a < p.mesh.num_nodes(); ++a) p.hinge->follow_weights[a] = (p.mesh.nodes(0, a) - x0) / (x1 - x0);
  State weighted;
  ASSERT_GT(Assembler(p).following_nodes(), following_by_length);
  const SolveSummary c = solve(p, options, &weighted);
  ASSERT_TRUE(c.converged) << c.report();
  EXPECT_NEAR(c.steps[0].hinge_angle, a.steps[0].hinge_angle, 1e-10);
  EXPECT_NEAR(c.steps[1].hinge_moment, a.steps[1].hinge_moment, 1e-8 * std::abs(a.steps[1].hinge_moment));
  EXPECT_LT((weighted.displacement - plain.displacement).cwiseAbs().maxCoeff(), 1e-8);
}

namespace {

// One increment of a pre-stretched bar under an end traction, solved to round-off; the residual
// history of the increment.
std::vector<double> newton_residuals(const Eigen::Vector3d& size, int nx, int nyz,
                                     VolumeAveraging averaging, double energy_line_search = 0.0) {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), size, nx, nyz, nyz);
  distort_interior(p.mesh, 0.3, 4);
  p.volume_averaging = averaging;
  RegionSetup r = solid_region();
  r.fibre = Eigen::Vector3d::UnitX();
  p.regions = {r};
  DirichletCondition fix;
  fix.node_set = "xmin";
  p.dirichlet = {fix};
  set_traction_step(p, Eigen::Vector3d(0.0005, 0.0, 0.0), FibreLoad{0.05, 0.0}, 1);
  SolverOptions options;
  options.residual_tolerance = 1e-13;
  options.absolute_residual_tolerance = 1e-13;
  options.energy_line_search = energy_line_search;
  const SolveSummary s = solve(p, options);
  EXPECT_EQ(s.steps[0].energy_searched_steps, 0);
  EXPECT_TRUE(s.converged) << s.report();
  EXPECT_EQ(s.steps[0].increments, 1);
  EXPECT_EQ(s.steps[0].failed_increments, 0);
  EXPECT_LE(s.steps[0].history.back().newton_iterations, 8);
  return s.steps[0].history.back().residual_norms;
}

// Near the solution r_{k+1} <= C r_k² with a bounded C: normalize by r_0 and require the ratio to
// stay bounded while r_k falls by orders of magnitude (pairs ending at round-off, below 1e-10 r_0,
// say nothing about the rate).
void expect_quadratic(const std::vector<double>& r_k) {
  ASSERT_GE(r_k.size(), 4u);
  const double r0 = r_k.front();
  int checked = 0;
  for (std::size_t k = 0; k + 1 < r_k.size(); ++k) {
    const double e = r_k[k] / r0, e1 = r_k[k + 1] / r0;
    if (e < 0.1 && e1 > 1e-10) {
      EXPECT_LT(e1 / (e * e), 10.0) << "k = " << k;
      ++checked;
    }
  }
  EXPECT_GE(checked, 1);
  EXPECT_LT(r_k.back(), 1e-10 * r0);
}

}  // namespace

// A residual ratio measures the rate only where the residual tracks the error, that is on a
// well-conditioned problem. The slender bar (20 × 5 × 5 mm; tangent eigenvalues at the solution
// from 1.1e-4 to 59 N/mm, a dense check outside this test) shows it for nodal volumes; with patch
// volumes one step of that bar's pre-asymptotic phase stays above the bound (1.35e-6 → 4.8e-7 N,
// then 3e-14), so patch volumes are shown on a stubbier bar (8 × 6 × 6 mm; 1e-3 to 40 N/mm),
// where nodal volumes in turn have one such step (5.2e-7 → 3.8e-9 N).
TEST(FeSolver, NewtonConvergesQuadratically) {
  expect_quadratic(newton_residuals(Eigen::Vector3d(20, 5, 5), 6, 2, VolumeAveraging::nodal));
  expect_quadratic(newton_residuals(Eigen::Vector3d(8, 6, 6), 4, 3, VolumeAveraging::patch));
}

TEST(FeSolver, PseudoTransientReachesTheLoadSteppedEquilibrium) {
  // A pre-stretched, activated bar with oblique fibres, bent by an end traction. The reference is
  // load-controlled Newton in 10 increments. In one increment Newton fails (25 iterations, with
  // and without line search); the pseudo-transient continuation must then solve that increment,
  // reach the same equilibrium, and end with Newton-like steps.
  Problem p = bent_activated_bar();
  SolverOptions options;
  options.residual_tolerance = 1e-11;
  options.growth_factor = 1.0;
  SolverOptions newton_only = options;
  newton_only.pseudo_transient = false;
  State reference;
  const SolveSummary a = solve(p, newton_only, &reference);
  ASSERT_TRUE(a.converged) << a.report();
  EXPECT_EQ(a.steps[0].failed_increments, 0);

  p.steps[0].increments = 1;
  const SolveSummary newton_one = solve(p, newton_only);
  EXPECT_GE(newton_one.steps[0].failed_increments, 1);   // Newton alone must cut back

  State state;
  const SolveSummary b = solve(p, options, &state);
  ASSERT_TRUE(b.converged) << b.report();
  EXPECT_EQ(b.steps[0].increments, 1);
  EXPECT_EQ(b.steps[0].failed_increments, 0);
  EXPECT_EQ(b.steps[0].pseudo_transient_increments, 1);
  const double u_max = reference.displacement.cwiseAbs().maxCoeff();
  ASSERT_GT(u_max, 0.1);   // a real deformation (mm)
  EXPECT_LT((state.displacement - reference.displacement).cwiseAbs().maxCoeff(), 1e-6 * u_max);
  // δ ∝ ‖R‖ vanishes, so the last step is a Newton step: a constant pseudo time step would only
  // reduce the residual by a fixed factor.
  const std::vector<double>& r = b.steps[0].history.back().residual_norms;
  ASSERT_GE(r.size(), 3u);
  EXPECT_LT(r.back(), 1e-3 * r[r.size() - 2]);

  // With the shift also decaying per iteration: the same equilibrium, and the iterations it took
  // (the decay changes the path; a different count shows the option reaches the iteration).
  SolverOptions decaying = options;
  decaying.pseudo_transient_decay = 0.5;
  State state_decay;
  const SolveSummary c = solve(p, decaying, &state_decay);
  ASSERT_TRUE(c.converged) << c.report();
  EXPECT_EQ(c.steps[0].pseudo_transient_increments, 1);
  EXPECT_LT((state_decay.displacement - reference.displacement).cwiseAbs().maxCoeff(), 1e-6 * u_max);
  EXPECT_NE(c.steps[0].history.back().residual_norms.size(), r.size());
}

TEST(FeSolver, DivergenceTestWantsTwoRaisedResidualsInARow) {
  // One raised residual is what a good full step of nearly incompressible tissue may give; two in
  // a row far above the start end the attempt (the 45k spindle's increment to α = 0.9: 4e-3,
  // then 16 and 9.7 N).
  EXPECT_TRUE(diverging({4e-3, 16.0, 9.7}, 100.0));
  EXPECT_FALSE(diverging({4e-3, 16.0, 0.2}, 100.0));        // back below 100 × the start
  EXPECT_FALSE(diverging({4e-3, 16.0}, 100.0));             // one step only
  EXPECT_FALSE(diverging({0.17, 0.17, 0.033, 0.2}, 100.0)); // the increment to α = 0.2
  EXPECT_TRUE(diverging({1.0, 0.5, 200.0, 300.0}, 100.0));  // later in the solve as well
  EXPECT_FALSE(diverging({4e-3, 16.0, 9.7}, 0.0));          // off
  EXPECT_FALSE(diverging({4e-3, 0.3, 0.3}, 100.0));         // 75 × the start
}

TEST(FeSolver, CrawlTestProjectsTheGeometricRate) {
  // ‖R_k‖ = q^k: reaching the target t takes log t / log q iterations in all, whatever k, so the
  // test must fire exactly when that total exceeds the budget.
  const double q = 0.95, target = 0.02;
  const double total = std::log(target) / std::log(q);   // 76.3
  std::vector<double> norms;
  for (int k = 0; k <= 10; ++k) norms.push_back(std::pow(q, k));
  double rate = 0.0, needed = 0.0;
  EXPECT_TRUE(crawling(norms, 10, target, static_cast<int>(std::floor(total)), &rate, &needed));
  EXPECT_NEAR(rate, q, 1e-12);
  EXPECT_NEAR(10.0 + needed, total, 1e-9);
  EXPECT_FALSE(crawling(norms, 10, target, static_cast<int>(std::ceil(total))));
  EXPECT_FALSE(crawling(norms, 11, target, 10));   // not enough iterations yet
  EXPECT_FALSE(crawling(norms, 0, target, 10));    // off
  EXPECT_FALSE(crawling(norms, 10, 2.0, 10));      // converged already
  // One rise inside the window: a pseudo-transient iterate passing a snap, not a crawl.
  std::vector<double> bump = norms;
  bump[5] = 2.0 * bump[4];
  EXPECT_FALSE(crawling(bump, 10, target, 20));
  // A fast linear rate (q = 0.5) reaches the target within the budget.
  std::vector<double> fast;
  for (int k = 0; k <= 10; ++k) fast.push_back(std::pow(0.5, k));
  EXPECT_FALSE(crawling(fast, 10, target, 20));
  // A fast rate whose projection overruns a small budget: stopping it would throw away an
  // attempt that is about to converge.
  std::vector<double> newton_like;
  for (int k = 0; k <= 10; ++k) newton_like.push_back(std::pow(0.38, k));
  const double newton_like_total = std::log(1e-8) / std::log(0.38);   // 19.1
  EXPECT_GT(newton_like_total, 15.0);
  EXPECT_FALSE(crawling(newton_like, 10, 1e-8, 15, &rate, &needed));
  EXPECT_NEAR(rate, 0.38, 1e-12);
  EXPECT_NEAR(10.0 + needed, newton_like_total, 1e-9);
}

TEST(FeSolver, CrawlingPseudoTransientIsCutBackEarly) {
  // The one-increment bent bar needs pseudo-transient continuation. With a pseudo time step a
  // thousand times smaller than the default the damped iteration crawls: the crawl test must
  // give up on it long before the whole budget, and the cut-back increments must reach the
  // load-stepped equilibrium.
  Problem p = bent_activated_bar();
  SolverOptions options;
  options.residual_tolerance = 1e-11;
  options.growth_factor = 1.0;
  options.pseudo_transient = false;
  State reference;
  ASSERT_TRUE(solve(p, options, &reference).converged);

  p.steps[0].increments = 1;
  options.pseudo_transient = true;
  options.pseudo_transient_shift = 1.0;   // 1000 × the default δ0
  options.crawl_window = 10;
  State state;
  const SolveSummary crawl = solve(p, options, &state);
  ASSERT_TRUE(crawl.converged) << crawl.report();
  const IncrementRecord& first = crawl.steps[0].history.front();
  ASSERT_FALSE(first.converged);
  EXPECT_NE(first.message.find("crawling"), std::string::npos) << first.message;
  // A deliberate stop says so, without KINSOL's "the Jacobian routine failed" that follows it.
  EXPECT_NE(first.message.find("): stopped: crawling"), std::string::npos) << first.message;
  EXPECT_EQ(first.message.find("Jacobian"), std::string::npos) << first.message;
  options.crawl_window = 0;
  const SolveSummary patient = solve(p, options);
  const IncrementRecord& first_patient = patient.steps[0].history.front();
  ASSERT_FALSE(first_patient.converged);
  EXPECT_EQ(first_patient.message.find("crawling"), std::string::npos);
  // The Newton attempts before it are the same; the crawl test saves most of the 80 iterations.
  EXPECT_GE(first_patient.newton_iterations - first.newton_iterations, 50)
      << first.newton_iterations << " against " << first_patient.newton_iterations;
  const double u_max = reference.displacement.cwiseAbs().maxCoeff();
  EXPECT_LT((state.displacement - reference.displacement).cwiseAbs().maxCoeff(), 1e-6 * u_max);
}

// The 10-increment bent bar solved to 1e-11 with the default solver and again with one option
// changed: both runs, each required to converge, and how far apart their equilibria are
// relative to the largest displacement.
struct BentBarPair {
  SolveSummary plain, changed;
  double relative_difference = 0.0;
};
BentBarPair bent_bar_with_and_without(const std::function<void(SolverOptions&)>& change) {
  const Problem p = bent_activated_bar();
  SolverOptions options;
  options.residual_tolerance = 1e-11;
  options.growth_factor = 1.0;
  State plain_state, changed_state;
  BentBarPair out;
  out.plain = solve(p, options, &plain_state);
  change(options);
  out.changed = solve(p, options, &changed_state);
  EXPECT_TRUE(out.plain.converged) << out.plain.report();
  EXPECT_TRUE(out.changed.converged) << out.changed.report();
  out.relative_difference = (changed_state.displacement - plain_state.displacement).cwiseAbs().maxCoeff() /
                            plain_state.displacement.cwiseAbs().maxCoeff();
  return out;
}

TEST(FeSolver, ReusedFactorizationsReachTheSameEquilibrium) {
  // Every tangent factored, and factors reused as MINRES preconditioners: the same equilibrium to
  // 1e-8 of the largest displacement, fewer factorizations, and no more Newton iterations (the
  // reused solves are converged linear solves, not approximations of the Newton step).
  const BentBarPair run = bent_bar_with_and_without([](SolverOptions& o) { o.reuse_factorization = true; });
  const StepSummary &f = run.plain.steps.at(0), &r = run.changed.steps.at(0);
  EXPECT_EQ(f.reused_factors, 0);
  EXPECT_GT(r.reused_factors, 0);
  EXPECT_LT(r.factorizations, f.factorizations);
  EXPECT_LE(r.newton_iterations, f.newton_iterations);
  EXPECT_LT(run.relative_difference, 1e-8);
}

TEST(FeSolver, ChordStepsReachTheSameEquilibriumWithFewerTangents) {
  // With chord steps (SolverOptions::chord_below): where a Newton step has cut the residual
  // tenfold to near the tolerance, the next one reuses its positive definite tangent and factor.
  // The same equilibrium to 1e-8 of the largest displacement, and each chord step one
  // factorization fewer.
  const BentBarPair run = bent_bar_with_and_without([](SolverOptions& o) { o.chord_below = 1e6; });
  const StepSummary &n = run.plain.steps.at(0), &c = run.changed.steps.at(0);
  EXPECT_EQ(n.chord_steps, 0);
  EXPECT_GT(c.chord_steps, 0);
  EXPECT_EQ(c.factorizations + c.chord_steps, c.newton_iterations);
  EXPECT_EQ(n.factorizations, n.newton_iterations);
  EXPECT_LT(c.factorizations, n.factorizations);
  EXPECT_LT(run.relative_difference, 1e-8);
  std::printf("Newton %d iterations, %d factorizations; with chord steps %d iterations, %d factorizations, "
              "%d chord steps\n", n.newton_iterations, n.factorizations, c.newton_iterations, c.factorizations,
              c.chord_steps);
}

// A coarse spindle held at both tendon ends, belly pre-stretched by 0.1 and then fully activated
// in 10 increments: the activation makes most tangents indefinite (soft matrix under active
// stress), so its Newton steps are MINRES solves with a shifted factor.
Problem isometric_spindle(double refinement, SpindleProfile profile = SpindleProfile::fusiform) {
  Problem p;
  SpindleOptions mesh_options;
  mesh_options.refinement = refinement;
  mesh_options.profile = profile;
  p.mesh = spindle_mesh(mesh_options);
  for (const std::string& name : p.mesh.region_names) {
    RegionSetup r = solid_region(name);
    r.fibre = Eigen::Vector3d::UnitZ();
    if (name.rfind("tendon", 0) == 0) r.material = MaterialParameters::tendon();
    if (name.rfind("transition", 0) == 0) r.material = MaterialParameters::transition();
    p.regions.push_back(r);
  }
  DirichletCondition origin, insertion;
  origin.node_set = "origin";
  insertion.node_set = "insertion";
  p.dirichlet = {origin, insertion};
  LoadStep activate;
  activate.fibre["belly"] = FibreLoad{0.1, 1.0};
  activate.increments = 10;
  p.steps = {activate};
  return p;
}

TEST(FeSolver, InexactNewtonStepsReachTheSameEquilibrium) {
  // Linear solves to 1e-10 against the forcing term (SolverOptions::forcing_max): the same
  // equilibrium to the convergence tolerance's order, with fewer MINRES iterations and at most a
  // few more Newton iterations.
  const Problem p = isometric_spindle(0.5);
  SolverOptions exact_options;
  exact_options.growth_factor = 1.0;
  exact_options.residual_tolerance = 1e-10;
  exact_options.forcing_max = 0.0;
  SolverOptions inexact_options = exact_options;
  inexact_options.forcing_max = 1e-2;
  State exact_state, inexact_state;
  const SolveSummary exact = solve(p, exact_options, &exact_state);
  const SolveSummary inexact = solve(p, inexact_options, &inexact_state);
  ASSERT_TRUE(exact.converged) << exact.report();
  ASSERT_TRUE(inexact.converged) << inexact.report();
  const StepSummary &e = exact.steps[0], &i = inexact.steps[0];
  ASSERT_GT(e.minres_iterations, 0);   // the premise: indefinite tangents solved by MINRES
  EXPECT_LT(i.minres_iterations, e.minres_iterations);
  EXPECT_LE(i.newton_iterations, e.newton_iterations + 3);
  const double u_max = exact_state.displacement.cwiseAbs().maxCoeff();
  EXPECT_LT((inexact_state.displacement - exact_state.displacement).cwiseAbs().maxCoeff(),
            1e-6 * u_max);
  std::printf("MINRES %ld -> %ld, Newton %d -> %d, u_max %.4f mm\n", e.minres_iterations,
              i.minres_iterations, e.newton_iterations, i.newton_iterations, u_max);
}

// A 10 × 2 × 2 mm bar of 4 × 1 × 1 cells, held at x = 0, for the failure reports.
Problem held_small_bar() {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 2, 2), 4, 1, 1);
  p.regions = {solid_region()};
  DirichletCondition fix;
  fix.node_set = "xmin";
  p.dirichlet = {fix};
  return p;
}

// An increment that runs out of Newton iterations names where its largest residual is left: a
// node (free: not on the held end) and its region.
TEST(FeSolver, TangentPredictorStartsPrescribedStepsNearTheirEquilibrium) {
  // A muscle block stretched by 20 % (a prescribed displacement of its x = 20 face, the x = 0
  // face sliding on its plane) and a hinged bar turned by a prescribed 0.15 rad: the first
  // increment of each step starts from the linearized solution instead of the jump of the
  // prescribed nodes. Same equilibrium, a far smaller starting residual, fewer iterations (the
  // predictor's solve counted as one).
  Problem block;
  block.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(20, 5, 5), 8, 2, 2);
  block.regions = {solid_region()};
  block.regions[0].fibre = Eigen::Vector3d::UnitX();
  DirichletCondition slide, stretch, ey, ez;
  slide.node_set = "xmin";
  slide.fixed = {true, false, false};
  ey.node_set = "ymin";
  ey.fixed = {false, true, false};
  ez.node_set = "zmin";
  ez.fixed = {false, false, true};
  stretch.node_set = "xmax";
  stretch.fixed = {true, false, false};
  stretch.displacement = Eigen::Vector3d(4.0, 0.0, 0.0);
  block.dirichlet = {slide, ez, ey, stretch};
  LoadStep pull;
  pull.displacement_scale = 1.0;
  pull.increments = 5;
  block.steps = {pull};

  Problem lever = hinged_bar_problem();
  LoadStep turn;
  turn.hinge_angle = 0.15;
  turn.increments = 1;
  lever.steps = {turn};

  for (Problem* p : {&block, &lever}) {
    SCOPED_TRACE(p == &block ? "block" : "lever");
    SolverOptions options;
    options.residual_tolerance = 1e-11;
    options.growth_factor = 1.0;
    State with_state, without_state;
    const SolveSummary with = solve(*p, options, &with_state);
    options.tangent_predictor = false;
    const SolveSummary without = solve(*p, options, &without_state);
    ASSERT_TRUE(with.converged) << with.report();
    ASSERT_TRUE(without.converged) << without.report();
    const IncrementRecord &a = with.steps[0].history.at(0), &b = without.steps[0].history.at(0);
    EXPECT_LT(a.residual_norms.at(0), 0.05 * b.residual_norms.at(0));
    EXPECT_LT(a.newton_iterations, b.newton_iterations);
    const double u_max = without_state.displacement.cwiseAbs().maxCoeff();
    EXPECT_LT((with_state.displacement - without_state.displacement).cwiseAbs().maxCoeff(), 1e-8 * u_max);
  }
}

TEST(FeSolver, QuadraticExtrapolationStartsTurningIncrementsNearerTheirEquilibrium) {
  // The hinged bar turned by a prescribed 0.6 rad in 6 equal increments: its free end follows the
  // rigid body on an arc, which the secant through the last two equilibria misses by O(Δθ²) and
  // the parabola through the last three by O(Δθ³). From the third increment on, the parabola
  // starts nearer the equilibrium; the equilibrium is the same.
  Problem lever = hinged_bar_problem();
  LoadStep turn;
  turn.hinge_angle = 0.6;
  turn.increments = 6;
  lever.steps = {turn};
  SolverOptions options;
  options.residual_tolerance = 1e-11;
  options.growth_factor = 1.0;
  options.quadratic_extrapolation = true;
  State with_state, without_state;
  const SolveSummary with = solve(lever, options, &with_state);
  options.quadratic_extrapolation = false;
  const SolveSummary without = solve(lever, options, &without_state);
  ASSERT_TRUE(with.converged) << with.report();
  ASSERT_TRUE(without.converged) << without.report();
  const auto &a = with.steps[0].history, &b = without.steps[0].history;
  ASSERT_EQ(a.size(), 6u);
  ASSERT_EQ(b.size(), 6u);
  for (std::size_t k = 0; k < 2; ++k)   // no parabola yet: the same start
    EXPECT_EQ(a[k].residual_norms.at(0), b[k].residual_norms.at(0)) << k;
  for (std::size_t k = 2; k < 6; ++k) {
    EXPECT_LT(a[k].residual_norms.at(0), 0.5 * b[k].residual_norms.at(0)) << k;
    std::printf("increment %zu: start |R| %.3g N (secant %.3g N)\n", k + 1, a[k].residual_norms[0],
                b[k].residual_norms[0]);
  }
  EXPECT_LE(with.steps[0].newton_iterations, without.steps[0].newton_iterations);
  const double u_max = without_state.displacement.cwiseAbs().maxCoeff();
  EXPECT_LT((with_state.displacement - without_state.displacement).cwiseAbs().maxCoeff(), 1e-8 * u_max);
}

// A step that changes an activation starts as without the predictor that `option` switches
// (SolverOptions: the tangent predictor and the parabola leave such steps alone): the same
// iterations in every increment and the same state.
void expect_activation_step_unchanged_by(bool SolverOptions::*option) {
  Problem p = bent_activated_bar();
  SolverOptions options;
  options.*option = true;
  State with_state, without_state;
  const SolveSummary with = solve(p, options, &with_state);
  options.*option = false;
  const SolveSummary without = solve(p, options, &without_state);
  ASSERT_TRUE(with.converged) << with.report();
  ASSERT_EQ(with.steps[0].history.size(), without.steps[0].history.size());
  for (std::size_t k = 0; k < with.steps[0].history.size(); ++k)
    EXPECT_EQ(with.steps[0].history[k].residual_norms, without.steps[0].history[k].residual_norms) << k;
  EXPECT_EQ(with_state.displacement, without_state.displacement);
}

TEST(FeSolver, QuadraticExtrapolationLeavesActivationStepsAlone) {
  expect_activation_step_unchanged_by(&SolverOptions::quadratic_extrapolation);
}

TEST(FeSolver, TangentPredictorLeavesActivationStepsAlone) {
  expect_activation_step_unchanged_by(&SolverOptions::tangent_predictor);
}

TEST(FeSolver, FailedIncrementNamesItsLargestResidual) {
  Problem p = held_small_bar();
  set_traction_step(p, Eigen::Vector3d(0.0, -0.002, 0.0), FibreLoad{0.0, 0.0}, 1);
  SolverOptions options;
  options.max_newton_iterations = 1;
  options.residual_tolerance = 1e-14;
  options.absolute_residual_tolerance = 1e-14;
  options.pseudo_transient = false;
  options.retry_other_strategy = false;
  options.min_increment = 0.5;
  const SolveSummary s = solve(p, options);
  ASSERT_FALSE(s.converged);
  const std::string& m = s.steps[0].message;
  EXPECT_NE(m.find("largest residual"), std::string::npos) << m;
  EXPECT_NE(m.find("(region 'solid')"), std::string::npos) << m;
  const auto at = m.find(" at node ");
  ASSERT_NE(at, std::string::npos) << m;
  const int node = std::stoi(m.substr(at + 9));
  ASSERT_GE(node, 0);
  ASSERT_LT(node, p.mesh.num_nodes());
  EXPECT_GT(p.mesh.nodes(0, node), 0.0);   // a free node, not on the held end x = 0
}

// A solve that fails after passing within stall_acceptance times the tolerance ends at the best
// state it evaluated. A bar's single increment is given the k Newton iterations that first reach
// a new smallest residual r_k after the first; the reference is the same k iterations run to a
// tolerance that accepts their end, so both must end at the same state, and the stall must accept
// it only within its factor.
TEST(FeSolver, StallAcceptanceEndsAtTheBestState) {
  Problem p = held_small_bar();
  set_traction_step(p, Eigen::Vector3d(0.01, 0.0, 0.0), FibreLoad{0.0, 0.0}, 1);
  SolverOptions options;
  options.residual_tolerance = 0.0;   // the absolute test alone
  options.pseudo_transient = false;
  options.retry_other_strategy = false;
  options.min_increment = 1.0;   // no cut-back: a failed increment fails the step
  options.tangent_predictor = false;   // whose solve would count as an iteration

  // Newton's residuals to 1e-14: 0.013, 0.69, 0.026, 0.016, 6.5e-4, 1.5e-4, ... N; k = 4.
  SolverOptions tight = options;
  tight.absolute_residual_tolerance = 1e-14;
  const SolveSummary full = solve(p, tight);
  ASSERT_TRUE(full.converged) << full.report();
  const std::vector<double> r = full.steps[0].history.back().residual_norms;
  std::size_t k = 2;
  while (k + 1 < r.size() && !(r[k] < *std::min_element(r.begin(), r.begin() + k))) ++k;
  ASSERT_LT(k + 1, r.size());   // a new smallest residual before the last
  ASSERT_GE(k, 3u);             // after a raised one: the best state is not the last but one
  const double r_k = r[k];
  SolverOptions loose = options;
  loose.absolute_residual_tolerance = 1.01 * r_k;
  State reference;
  const SolveSummary at_k = solve(p, loose, &reference);
  ASSERT_TRUE(at_k.converged) << at_k.report();
  ASSERT_EQ(at_k.steps[0].newton_iterations, static_cast<int>(k));

  // The tolerance at r_k / 1.5, k iterations: they fail, r_k is within a factor 2 but not 1.2.
  options.absolute_residual_tolerance = r_k / 1.5;
  options.max_newton_iterations = static_cast<int>(k);
  const SolveSummary off = solve(p, options);
  EXPECT_FALSE(off.converged);
  EXPECT_EQ(off.steps[0].stall_accepted, 0);
  options.stall_acceptance = 1.2;
  const SolveSummary narrow = solve(p, options);
  EXPECT_FALSE(narrow.converged);
  EXPECT_EQ(narrow.steps[0].stall_accepted, 0);

  options.stall_acceptance = 2.0;
  State state;
  const SolveSummary accepted = solve(p, options, &state);
  ASSERT_TRUE(accepted.converged) << accepted.report();
  EXPECT_EQ(accepted.steps[0].stall_accepted, 1);
  EXPECT_EQ(accepted.steps[0].failed_increments, 0);
  const IncrementRecord& record = accepted.steps[0].history.back();
  EXPECT_NE(record.message.find("at its best iterate, 1.5 times the tolerance"), std::string::npos)
      << record.message;
  EXPECT_NEAR(record.residual_norms.back(), r_k, 1e-12 * r_k);
  const double u_max = reference.displacement.cwiseAbs().maxCoeff();
  ASSERT_GT(u_max, 1e-3);
  EXPECT_LT((state.displacement - reference.displacement).cwiseAbs().maxCoeff(), 1e-12 * u_max);
  // The support's reaction is that state's, not the start's (0) or the last iterate's.
  const Eigen::Vector3d f = accepted.steps[0].reaction_force.at("xmin");
  const Eigen::Vector3d f_ref = at_k.steps[0].reaction_force.at("xmin");
  ASSERT_GT(f_ref.norm(), 1e-3);
  EXPECT_LT((f - f_ref).norm(), 1e-10 * f_ref.norm());

  // The best state need not be the last: one iteration raises ‖R‖ from r_0 to r_1 > r_0, so at a
  // tolerance of r_0 / 1.5 the increment ends where it started (the reference configuration).
  ASSERT_GT(r[1], r[0]);
  options.absolute_residual_tolerance = r[0] / 1.5;
  options.max_newton_iterations = 1;
  State start;
  const SolveSummary at_start = solve(p, options, &start);
  ASSERT_TRUE(at_start.converged) << at_start.report();
  EXPECT_EQ(at_start.steps[0].stall_accepted, 1);
  EXPECT_EQ(start.displacement.cwiseAbs().maxCoeff(), 0.0);
}

TEST(FeSolver, AbsurdLoadEndsWithFailureReport) {
  Problem p = held_small_bar();
  Traction t;
  t.face_set = "xmax";
  t.traction = Eigen::Vector3d(-1e4, 0, 0);   // crushes the bar through itself
  p.tractions = {t};
  LoadStep step;
  step.name = "crush";
  step.traction_scale = 1.0;
  step.increments = 1;
  p.steps = {step};
  SolverOptions options;
  options.min_increment = 1e-2;
  options.max_newton_iterations = 15;
  State state;
  const SolveSummary s = solve(p, options, &state);
  EXPECT_FALSE(s.converged);
  ASSERT_EQ(s.steps.size(), 1u);
  EXPECT_FALSE(s.steps[0].converged);
  EXPECT_NE(s.steps[0].message.find("crush"), std::string::npos);
  EXPECT_NE(s.steps[0].message.find("residual norms"), std::string::npos);
  EXPECT_GE(s.steps[0].failed_increments, 6);
  // The state keeps the last converged configuration (finite).
  EXPECT_TRUE(state.displacement.allFinite());
  EXPECT_FALSE(s.report().empty());
  EXPECT_FALSE(s.to_json()["steps"][0]["converged"].get<bool>());
}

// The kept-belly spindle's second activation increment: the secant from the first overshoots (the
// response stiffens as the tendons stretch), and full Newton from it fails within 8 iterations.
// Retried from the last equilibrium it converges there, in fewer iterations than the line search
// and the pseudo-transient continuation need without the retry, at the same equilibrium; a shorter
// budget for the start from the secant (SolverOptions::secant_attempt_iterations) ends it sooner.
TEST(FeSolver, FailedSecantStartIsRetriedFromTheLastEquilibrium) {
  Problem p = isometric_spindle(0.7, SpindleProfile::kept_belly);
  LoadStep pre;
  pre.fibre["belly"] = FibreLoad{0.1, 0.0};
  pre.increments = 1;
  p.steps.insert(p.steps.begin(), pre);
  SolverOptions options;
  options.growth_factor = 1.0;
  options.max_newton_iterations = 8;
  State retried_state, plain_state;
  const SolveSummary retried = solve(p, options, &retried_state);
  options.retry_from_last_equilibrium = false;
  const SolveSummary plain = solve(p, options, &plain_state);
  ASSERT_TRUE(retried.converged) << retried.report();
  ASSERT_TRUE(plain.converged) << plain.report();
  const StepSummary &r = retried.steps[1], &n = plain.steps[1];
  ASSERT_EQ(r.history.size(), 10u);
  ASSERT_EQ(n.history.size(), 10u);
  EXPECT_EQ(r.history[1].message, "full Newton from the last equilibrium");
  EXPECT_EQ(n.history[1].message, "pseudo-transient");   // after full Newton and the line search
  EXPECT_LT(r.history[1].newton_iterations, n.history[1].newton_iterations);
  EXPECT_LT(r.newton_iterations, n.newton_iterations);
  const double u_max = plain_state.displacement.cwiseAbs().maxCoeff();
  EXPECT_LT((retried_state.displacement - plain_state.displacement).cwiseAbs().maxCoeff(), 1e-6 * u_max);
  // With a budget of 3 for the start from the secant, the retry begins 5 iterations sooner and
  // takes the same path from the same equilibrium.
  options.retry_from_last_equilibrium = true;
  options.secant_attempt_iterations = 3;
  State budgeted_state;
  const SolveSummary budgeted = solve(p, options, &budgeted_state);
  ASSERT_TRUE(budgeted.converged) << budgeted.report();
  EXPECT_EQ(budgeted.steps[1].history[1].newton_iterations, r.history[1].newton_iterations - 5);
  EXPECT_EQ(budgeted.steps[1].history[1].message, "full Newton from the last equilibrium");
  EXPECT_LT((budgeted_state.displacement - retried_state.displacement).cwiseAbs().maxCoeff(), 1e-9 * u_max);
  std::printf("second increment %d against %d Newton iterations, the step %d against %d\n",
              r.history[1].newton_iterations, n.history[1].newton_iterations, r.newton_iterations,
              n.newton_iterations);
}

// Where no Newton step overshoots the energy's minimum along its line, the energy line search
// scales none and the solve is the same to the last bit: the residual KINSOL goes on from is the
// one the search evaluated at the full step (newton_residuals expects no scaled step).
TEST(FeSolver, EnergyLineSearchLeavesConvergingStepsAlone) {
  for (VolumeAveraging averaging : kBothAveragings) {
    const Eigen::Vector3d size(20, 5, 5);
    EXPECT_EQ(newton_residuals(size, 6, 2, averaging, 0.25), newton_residuals(size, 6, 2, averaging));
  }
}

// The bent, activated bar: its activation steps overshoot a few times along their lines, and the
// scaled steps lead to the same equilibrium.
TEST(FeSolver, EnergyLineSearchReachesTheSameEquilibrium) {
  Problem p = bent_activated_bar();
  SolverOptions options;
  options.residual_tolerance = 1e-11;
  State plain_state, searched_state;
  const SolveSummary plain = solve(p, options, &plain_state);
  options.energy_line_search = 0.25;
  const SolveSummary searched = solve(p, options, &searched_state);
  ASSERT_TRUE(plain.converged) << plain.report();
  ASSERT_TRUE(searched.converged) << searched.report();
  EXPECT_EQ(plain.steps[0].energy_searched_steps, 0);
  EXPECT_GT(searched.steps[0].energy_searched_steps, 0);
  const double u_max = plain_state.displacement.cwiseAbs().maxCoeff();
  EXPECT_GT(u_max, 1.0);   // mm
  EXPECT_LT((searched_state.displacement - plain_state.displacement).cwiseAbs().maxCoeff(), 1e-8 * u_max);
}
