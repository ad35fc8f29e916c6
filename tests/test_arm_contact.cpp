// FE-core additions for the arm: rigid-capsule penalty contact, springs to rigid anchors and the
// resultant force on a node set. Checked against finite differences of the energy and of the
// residual (θ couplings of carried capsules included), a block pressed onto a fixed capsule
// (contact force = applied load, penetration = force / k), and a spring on a hinge against the
// closed-form equilibrium sin θ = M / (k D ρ).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/contact.hpp"
#include "fe_backend/fe/forces.hpp"
#include "fe_backend/fe/solver.hpp"

using namespace prestretch::fe;

namespace {

RegionSetup solid_region() {
  RegionSetup r;
  r.name = "solid";
  r.material = MaterialParameters::muscle();
  r.fibre = Eigen::Vector3d(1.0, 0.3, 0.2);
  return r;
}

double interaction_energy(const Problem& p, const Eigen::Matrix3Xd& x, double theta) {
  std::vector<NodeInteraction> terms;
  node_interactions(p, x, theta, false, {}, terms);
  double e = 0.0;
  for (const auto& t : terms) e += t.energy;
  return e;
}

// One node inside a carried capsule and tied by a spring to a carried anchor.
Problem single_node_problem() {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 1, 1, 1);
  p.mesh.node_sets["probe"] = {0};
  RigidHinge h;
  h.node_set = "xmax";
  h.axis_point = Eigen::Vector3d(-3, 1, 2);
  h.axis_direction = Eigen::Vector3d(0.2, 0.1, 1.0);
  p.hinge = h;
  p.contacts.push_back({"bone", Eigen::Vector3d(-1, -2, -1), Eigen::Vector3d(2, 3, 1), 4.0, true,
                        "probe", 30.0});
  p.contacts.push_back({"rounded", Eigen::Vector3d(-1, -2, -1), Eigen::Vector3d(2, 3, 1), 4.0, false,
                        "probe", 20.0, 2.0});   // the rounded onset: gaps on both sides of s = 2 mm
  p.springs.push_back({"band", 0, Eigen::Vector3d(4, -2, 3), true, 7.0, 2.5});
  p.regions = {solid_region()};
  p.steps.push_back(LoadStep{});
  return p;
}

}  // namespace

TEST(Contact, NodeInteractionDerivativesMatchEnergyFiniteDifferences) {
  Problem p = single_node_problem();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  int checked = 0;
  for (int trial = 0; trial < 80; ++trial) {
    Eigen::Matrix3Xd x = p.mesh.nodes;
    x.col(0) = Eigen::Vector3d(0.5 + u(rng), 0.5 + u(rng), u(rng));
    const double theta = 0.4 * u(rng);
    std::vector<NodeInteraction> terms;
    node_interactions(p, x, theta, true, {}, terms);
    if (terms.size() != 3) continue;   // the node must be inside the capsules for this check
    ++checked;
    Eigen::Vector3d g = Eigen::Vector3d::Zero(), gxt = Eigen::Vector3d::Zero();
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    double gt = 0.0, gtt = 0.0;
    for (const auto& t : terms) {
      g += t.dx;
      gt += t.dtheta;
      H += t.dxdx;
      gxt += t.dxdtheta;
      gtt += t.dthetadtheta;
    }
    const double h = 1e-5;
    for (int c = 0; c < 3; ++c) {
      Eigen::Matrix3Xd xp = x, xm = x;
      xp(c, 0) += h;
      xm(c, 0) -= h;
      EXPECT_NEAR(g[c], (interaction_energy(p, xp, theta) - interaction_energy(p, xm, theta)) / (2 * h),
                  1e-6 * (1 + g.norm()));
      std::vector<NodeInteraction> tp, tm;
      node_interactions(p, xp, theta, false, {}, tp);
      node_interactions(p, xm, theta, false, {}, tm);
      Eigen::Vector3d gp = Eigen::Vector3d::Zero(), gm = Eigen::Vector3d::Zero();
      double tp_theta = 0, tm_theta = 0;
      for (const auto& t : tp) { gp += t.dx; tp_theta += t.dtheta; }
      for (const auto& t : tm) { gm += t.dx; tm_theta += t.dtheta; }
      for (int r = 0; r < 3; ++r) EXPECT_NEAR(H(r, c), (gp[r] - gm[r]) / (2 * h), 1e-5 * (1 + H.norm()));
      EXPECT_NEAR(gxt[c], (tp_theta - tm_theta) / (2 * h), 1e-5 * (1 + gxt.norm()));
    }
    EXPECT_NEAR(gt, (interaction_energy(p, x, theta + h) - interaction_energy(p, x, theta - h)) / (2 * h),
                1e-6 * (1 + std::abs(gt)));
    std::vector<NodeInteraction> tp, tm;
    node_interactions(p, x, theta + h, false, {}, tp);
    node_interactions(p, x, theta - h, false, {}, tm);
    double sp = 0, sm = 0;
    for (const auto& t : tp) sp += t.dtheta;
    for (const auto& t : tm) sm += t.dtheta;
    EXPECT_NEAR(gtt, (sp - sm) / (2 * h), 1e-5 * (1 + std::abs(gtt)));
  }
  EXPECT_GE(checked, 5);
}

TEST(Contact, AssembledTangentWithCarriedCapsuleMatchesResidualFiniteDifferences) {
  // A bar whose xmin end is carried by the hinge; its xmax end presses into a capsule that the
  // hinge also carries, and a spring ties a free node to a carried anchor: every coupling to θ.
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(12, 4, 4), 3, 2, 2);
  RigidHinge h;
  h.node_set = "xmin";
  h.axis_point = Eigen::Vector3d(-2, 2, 0);
  h.axis_direction = Eigen::Vector3d(0.05, 0.0, 1.0);
  h.mass = 1e-3;
  h.centre_of_mass = Eigen::Vector3d(6, 2, 2);
  p.hinge = h;
  p.regions = {solid_region()};
  p.contacts.push_back({"cap", Eigen::Vector3d(13.2, -1, -1), Eigen::Vector3d(13.2, 5, 5), 1.6, true,
                        "xmax", 40.0});
  p.contacts.push_back({"fixed", Eigen::Vector3d(6, -1.2, -2), Eigen::Vector3d(6, -1.2, 6), 1.5, false,
                        "ymin", 25.0, 0.3});   // rounded onset
  p.springs.push_back({"band", p.mesh.node_set("ymax")[3], Eigen::Vector3d(3, 9, 2), true, 5.0, -1.0});
  p.steps.push_back(LoadStep{});
  const Assembler as(p);
  LoadValues loads;
  loads.fibre.assign(p.mesh.region_names.size(), FibreLoad{0.1, 0.5});
  loads.gravity = Eigen::Vector3d(0, -9810, 0);
  loads.hinge_mode = HingeMode::moment;
  loads.hinge_moment = 3.0;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  Eigen::VectorXd z(as.num_equations());
  for (int i = 0; i < z.size(); ++i) z[i] = u(rng);
  z[as.theta_equation()] = 0.07;
  Eigen::Matrix3Xd x;
  as.positions(z, loads, x);
  std::vector<NodeInteraction> terms;
  std::vector<char> none;
  node_interactions(p, x, as.theta(z), false, none, terms);
  int carried_terms = 0;
  for (const auto& t : terms) carried_terms += std::abs(t.dtheta) > 0 ? 1 : 0;
  ASSERT_GE(carried_terms, 2);   // capsule contacts and the spring are active
  UpperMatrix K = as.pattern();
  ASSERT_TRUE(as.tangent(z, loads, K));
  const Eigen::MatrixXd Kd = K.dense();
  const int n = as.num_equations();
  Eigen::VectorXd Rp, Rm;
  const double step = 1e-6;
  double worst = 0.0;
  for (int j = 0; j < n; ++j) {
    Eigen::VectorXd zp = z, zm = z;
    zp[j] += step;
    zm[j] -= step;
    ASSERT_TRUE(as.residual(zp, loads, Rp));
    ASSERT_TRUE(as.residual(zm, loads, Rm));
    worst = std::max(worst, ((Rp - Rm) / (2 * step) - Kd.col(j)).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-5 * Kd.cwiseAbs().maxCoeff());
}

TEST(Contact, BlockPressedOntoFixedCapsuleCarriesTheAppliedLoad) {
  Problem p;
  p.mesh = box_mesh(Eigen::Vector3d(-5, 0, -5), Eigen::Vector3d(5, 4, 5), 4, 2, 4);
  p.regions = {solid_region()};
  p.regions[0].material.C1 = 0.05;   // a firmer block: the test is about the contact
  DirichletCondition lateral;
  lateral.node_set = "ymax";
  lateral.fixed = {true, false, true};
  p.dirichlet.push_back(lateral);
  const double pressure = 2e-3;   // MPa on the 10 x 10 mm top face: 0.2 N
  p.tractions.push_back({"ymax", Eigen::Vector3d(0, -pressure, 0)});
  const double k = 20.0, radius = 2.0;
  // The capsule (along x, below the block) overlaps the bottom face by 0.05 mm at the start.
  p.contacts.push_back({"rod", Eigen::Vector3d(-8, -radius + 0.05, 0), Eigen::Vector3d(8, -radius + 0.05, 0),
                        radius, false, "ymin", k});
  LoadStep s;
  s.traction_scale = 1.0;
  s.increments = 2;
  p.steps.push_back(s);
  State state;
  const SolveSummary summary = solve(p, SolverOptions{}, &state);
  ASSERT_TRUE(summary.converged) << summary.report();
  const Eigen::Matrix3Xd x = p.mesh.nodes + state.displacement;
  std::vector<NodeInteraction> terms;
  node_interactions(p, x, 0.0, false, {}, terms);
  Eigen::Vector3d contact = Eigen::Vector3d::Zero();
  double sum_depth = 0.0, max_depth = 0.0;
  for (const auto& t : terms) {
    contact -= t.dx;   // force of the capsule on the block
    sum_depth += t.dx.norm() / k;
    max_depth = std::max(max_depth, t.dx.norm() / k);
  }
  const double load = pressure * 100.0;
  EXPECT_NEAR(contact.y(), load, 1e-6 * load);
  // Penalty: each contact force is k times its depth, so the depths add up to load / k.
  EXPECT_NEAR(sum_depth, load / k, 1e-6 * load / k + 1e-3 * load / k);
  const Penetration pen = max_penetration(p, x, 0.0);
  // The block is free in y: it rises until the penalty carries the load.
  EXPECT_GE(pen.nodes_in_contact, 3);
  EXPECT_NEAR(pen.depth, max_depth, 1e-9);
  EXPECT_LT(pen.depth, load / k);
  EXPECT_EQ(pen.capsule, "rod");
}

TEST(Contact, SpringOnAHingeMatchesClosedFormEquilibrium) {
  // All mesh nodes fixed; the hinge carries only the spring anchor. Zero-length spring from the
  // fixed node at X0 = (D, 0, 0) to the anchor at (ρ, 0, 0) rotating about z through the origin:
  // E = const − k D ρ cos θ, so the moment M is balanced at sin θ = M / (k D ρ).
  Problem p;
  const double D = 4.0, rho = 10.0, k = 2.0, M = 50.0;
  p.mesh = box_mesh(Eigen::Vector3d(D, 0, 0), Eigen::Vector3d(D + 1, 1, 1), 1, 1, 1);
  p.mesh.node_sets["all"] = {0, 1, 2, 3, 4, 5, 6, 7};
  p.mesh.node_sets["none"] = {};
  int node = -1;
  for (int a = 0; a < p.mesh.num_nodes(); ++a)
    if (p.mesh.nodes.col(a).norm() == D) node = a;
  ASSERT_GE(node, 0);
  p.mesh.node_sets["tied"] = {node};
  p.regions = {solid_region()};
  p.dirichlet.push_back({"all", {true, true, true}, Eigen::Vector3d::Zero()});
  RigidHinge h;
  h.node_set = "none";
  p.hinge = h;
  p.springs.push_back({"band", node, Eigen::Vector3d(rho, 0, 0), true, k, 0.0});
  LoadStep s;
  s.hinge_moment = M;
  s.increments = 4;
  p.steps.push_back(s);
  State state;
  // The residual test bounds θ's error by tolerance × M / (k D ρ cos θ): 1e-8 would allow 8e-9.
  SolverOptions options;
  options.residual_tolerance = 1e-12;
  const SolveSummary summary = solve(p, options, &state);
  ASSERT_TRUE(summary.converged) << summary.report();
  const double expected = std::asin(M / (k * D * rho));
  EXPECT_NEAR(state.hinge_angle, expected, 1e-9);
  // The force on the tied node is the spring force k (anchor − X0).
  const Assembler as(p);
  const auto forces = node_set_forces(as, state, {"tied"});
  const Eigen::Vector3d anchor(rho * std::cos(expected), rho * std::sin(expected), 0.0);
  const Eigen::Vector3d spring = k * (anchor - Eigen::Vector3d(D, 0, 0));
  EXPECT_NEAR((forces.at("tied").force - spring).norm(), 0.0, 1e-8 * spring.norm());
}

TEST(Contact, ValidationNamesTheBadField) {
  Problem p = single_node_problem();
  p.contacts[0].node_set = "missing";
  EXPECT_THROW(
      {
        try {
          validate(p);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("contact capsule 'bone'"), std::string::npos);
          throw;
        }
      },
      std::invalid_argument);
  p = single_node_problem();
  p.springs[0].node = 99;
  EXPECT_THROW(validate(p), std::invalid_argument);
  p = single_node_problem();
  p.contacts[0].radius = 0.0;
  EXPECT_THROW(validate(p), std::invalid_argument);
}
