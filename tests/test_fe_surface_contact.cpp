// Contact of deformable bodies (fe/surface_contact.hpp): the closest point on a triangle against a
// dense sampling of the triangle, the slave-node block of the tangent against finite differences
// of the residual, and a block compressed by a nearly rigid punch against the same block with its
// top prescribed (the penalty error falling like 1/k).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/solver.hpp"
#include "fe_backend/fe/surface_contact.hpp"

using namespace prestretch::fe;

namespace {

// Two meshes in one: b's nodes and tets after a's, its region and node sets prefixed.
Mesh merge(const Mesh& a, const std::string& a_name, const Mesh& b, const std::string& b_name) {
  Mesh m;
  m.nodes.resize(3, a.num_nodes() + b.num_nodes());
  m.nodes << a.nodes, b.nodes;
  m.region_names = {a_name, b_name};
  for (const auto& t : a.tets) m.tets.push_back(t), m.tet_region.push_back(0);
  const int off = a.num_nodes();
  for (const auto& t : b.tets) {
    m.tets.push_back({t[0] + off, t[1] + off, t[2] + off, t[3] + off});
    m.tet_region.push_back(1);
  }
  for (const auto& [name, nodes] : a.node_sets) m.node_sets[a_name + "." + name] = nodes;
  for (const auto& [name, nodes] : b.node_sets) {
    auto& out = m.node_sets[b_name + "." + name];
    for (int n : nodes) out.push_back(n + off);
  }
  return m;
}

RegionSetup region(const std::string& name) {
  RegionSetup r;
  r.name = name;
  r.material = MaterialParameters::tendon();
  r.fibre = Eigen::Vector3d::UnitX();
  return r;
}

// Uniaxial compression of a 2 x 2 x 1 mm block by 0.05 mm: z held at the bottom, symmetry
// planes x = 0 and y = 0. Alone (`punch` false) its top is prescribed. With `punch`, a wider
// block whose nodes are all prescribed (a rigid flat punch, meshed 3 x 3 so that the block's top
// nodes project into its triangles at no special place) is pressed down on it, frictionless.
Problem compression(bool punch, double stiffness) {
  Problem p;
  const Mesh block = box_mesh({0, 0, 0}, {2, 2, 1}, 2, 2, 2);
  DirichletCondition hold{"zmin", {false, false, true}, Eigen::Vector3d::Zero()};
  DirichletCondition press{"zmax", {false, false, true}, Eigen::Vector3d(0, 0, -0.05)};
  DirichletCondition sym_x{"xmin", {true, false, false}, Eigen::Vector3d::Zero()};
  DirichletCondition sym_y{"ymin", {false, true, false}, Eigen::Vector3d::Zero()};
  if (!punch) {
    p.mesh = block;
    p.regions = {region("solid")};
    p.dirichlet = {hold, press, sym_x, sym_y};
  } else {
    p.mesh = merge(block, "lower", box_mesh({-0.3, -0.3, 1.0}, {2.6, 2.6, 1.5}, 3, 3, 1), "upper");
    p.regions = {region("lower"), region("upper")};
    for (DirichletCondition* d : {&hold, &sym_x, &sym_y}) d->node_set = "lower." + d->node_set;
    auto& punch_nodes = p.mesh.node_sets["upper.all"];
    for (int a = block.num_nodes(); a < p.mesh.num_nodes(); ++a) punch_nodes.push_back(a);
    press.node_set = "upper.all";
    press.fixed = {true, true, true};
    p.dirichlet = {hold, press, sym_x, sym_y};
    p.surface_contacts = {{"block-on-punch", "lower.zmax", {"upper"}, stiffness, 0.5, 0.5}};
  }
  LoadStep step;
  step.displacement_scale = 1.0;
  step.increments = 2;
  p.steps = {step};
  return p;
}

}  // namespace

TEST(FeSurfaceContact, ClosestPointOnTriangleMatchesDenseSampling) {
  const Eigen::Vector3d a(0.0, 0.0, 0.0), b(2.0, 0.3, 0.1), c(0.4, 1.5, -0.2);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.5, 3.0);
  const int n = 400;   // barycentric grid spacing 1/400
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d y(u(rng), u(rng), u(rng) - 0.75);
    std::array<double, 3> xi;
    const Eigen::Vector3d p = closest_point_on_triangle(a, b, c, y, xi);
    EXPECT_NEAR((xi[0] * a + xi[1] * b + xi[2] * c - p).norm(), 0.0, 1e-12);
    EXPECT_NEAR(xi[0] + xi[1] + xi[2], 1.0, 1e-12);
    for (double w : xi) EXPECT_GE(w, -1e-12);
    double sampled = std::numeric_limits<double>::infinity();
    for (int i = 0; i <= n; ++i)
      for (int j = 0; i + j <= n; ++j) {
        const Eigen::Vector3d q = a + (b - a) * (double(i) / n) + (c - a) * (double(j) / n);
        sampled = std::min(sampled, (q - y).norm());
      }
    const double d = (p - y).norm();
    EXPECT_LE(d, sampled + 1e-12);          // nothing on the triangle is closer
    EXPECT_GE(d, sampled - 2.0 * 2.1 / n);  // and the sampling gets within a grid cell of it
  }
}

TEST(FeSurfaceContact, SlaveBlockOfTheTangentMatchesFiniteDifferences) {
  // One node of the block pushed 0.1 mm into the punch, straight below the diagonal shared by
  // two coplanar triangles: d = m·(x_1 − x) is linear in x there (whichever triangle holds the
  // closest point), so the slave-node block f'(d) m mᵀ is exact. Without smoothing f = k d; with
  // smoothing s = 0.3 mm > d the rounded onset f = k d²/(2s).
  for (const double smoothing : {0.0, 0.3}) {
    Problem p = compression(true, 2.0);
    p.surface_contacts[0].smoothing = smoothing;
    Eigen::Matrix3Xd u = Eigen::Matrix3Xd::Zero(3, p.mesh.num_nodes());
    int slave = -1;
    for (int a : p.mesh.node_set("lower.zmax"))
      if (std::abs(p.mesh.nodes(0, a) - 1.0) < 1e-12 && std::abs(p.mesh.nodes(1, a) - 1.0) < 1e-12) slave = a;
    ASSERT_GE(slave, 0);
    u(2, slave) = 0.1;
    const Assembler as(p, &u);
    LoadValues loads;
    loads.fibre.assign(2, FibreLoad{});
    const Eigen::VectorXd z = as.unknowns(u, 0.0);
    UpperMatrix K = as.pattern();
    ASSERT_TRUE(as.tangent(z, loads, K));
    const Eigen::MatrixXd Kd = K.dense();
    const double h = 1e-6;
    for (int c = 0; c < 3; ++c) {
      const int j = as.equation(slave, c);
      ASSERT_GE(j, 0);
      Eigen::VectorXd zp = z, zm = z, Rp, Rm;
      zp[j] += h;
      zm[j] -= h;
      ASSERT_TRUE(as.residual(zp, loads, Rp));
      ASSERT_TRUE(as.residual(zm, loads, Rm));
      const Eigen::VectorXd fd = (Rp - Rm) / (2 * h);
      for (int r = 0; r < 3; ++r)
        EXPECT_NEAR(Kd(as.equation(slave, r), j), fd[as.equation(slave, r)], 1e-6) << "s = " << smoothing;
    }
    // The contact force on the slave node along the outward normal of the punch's bottom (−z),
    // on top of the element forces (compare with contact off).
    Problem off = p;
    off.surface_contacts.clear();
    const Assembler as_off(off, &u);
    Eigen::VectorXd R, R_off;
    ASSERT_TRUE(as.residual(z, loads, R));
    ASSERT_TRUE(as_off.residual(z, loads, R_off));
    const double f = smoothing > 0.0 ? 2.0 * 0.1 * 0.1 / (2.0 * smoothing) : 2.0 * 0.1;
    EXPECT_NEAR(R[as.equation(slave, 2)] - R_off[as.equation(slave, 2)], f, 1e-12);
    EXPECT_NEAR(R[as.equation(slave, 0)] - R_off[as.equation(slave, 0)], 0.0, 1e-12);
  }
}

TEST(FeSurfaceContact, RigidPunchCompressesLikeAPrescribedTop) {
  const SolveSummary alone = solve(compression(false, 0.0), SolverOptions{});
  ASSERT_TRUE(alone.converged) << alone.report();
  const double F = alone.steps[0].reaction_force.at("zmin").z();
  ASSERT_GT(F, 1e-3);   // N: compression pushes the bottom down
  double previous_error = 0.0;
  for (double k : {10.0, 100.0, 1000.0}) {
    const SolveSummary s = solve(compression(true, k), SolverOptions{});
    ASSERT_TRUE(s.converged) << "k = " << k << "\n" << s.report();
    const double Fk = s.steps[0].reaction_force.at("lower.zmin").z();
    const double Ftop = s.steps[0].reaction_force.at("upper.all").z();
    EXPECT_NEAR(Fk, -Ftop, 1e-8 * F);   // the force goes through the contact
    const double error = std::abs(Fk - F) / F;
    // The penalty layer (penetration about F / (9 k) per node) only adds compliance: error ~ 1/k.
    EXPECT_LT(Fk, F);
    if (previous_error > 0.0) EXPECT_LT(error, 0.2 * previous_error) << "k = " << k;
    if (k == 1000.0) EXPECT_LT(error, 1e-3);
    // Newton's tangent is exact against a rigid flat face: no cut-backs, few iterations.
    EXPECT_EQ(s.steps[0].failed_increments, 0);
    EXPECT_LE(s.steps[0].newton_iterations, 16);
    previous_error = error;
  }
  // No contact: the punch passes into the block, which carries nothing.
  const SolveSummary none = solve(compression(true, 0.0), SolverOptions{});
  ASSERT_TRUE(none.converged);
  EXPECT_NEAR(none.steps[0].reaction_force.at("lower.zmin").z(), 0.0, 1e-9);
}

namespace {
// Largest difference between the tangent and central differences of the residual over the
// equations of the nodes in contact (slave and triangle nodes), relative to the largest entry.
double contact_tangent_error(bool exact_tangent, int* terms_seen) {
  // Both blocks free (no Dirichlet conditions), every node moved at random by up to 0.05 mm so
  // that the punch's faces are tilted, and three of the block's top nodes pushed 0.08-0.15 mm up
  // into the punch, at places that are not special on its faces: the triangles under them turn
  // and the closest points slide when any of their nodes moves.
  Problem p = compression(true, 50.0);
  p.dirichlet.clear();
  p.surface_contacts[0].smoothing = 0.05;
  p.surface_contacts[0].exact_tangent = exact_tangent;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  Eigen::Matrix3Xd disp(3, p.mesh.num_nodes());
  for (int a = 0; a < p.mesh.num_nodes(); ++a) disp.col(a) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  int pushed = 0;
  for (int a : p.mesh.node_set("lower.zmax"))
    if (p.mesh.nodes(0, a) > 0.5 && p.mesh.nodes(1, a) > 0.5 && pushed < 3) disp(2, a) += 0.08 + 0.035 * pushed++;
  const Assembler as(p, &disp);
  LoadValues loads;
  loads.fibre.assign(2, FibreLoad{});
  const Eigen::VectorXd z = as.unknowns(disp, 0.0);
  Eigen::Matrix3Xd x = p.mesh.nodes + disp;
  std::vector<SurfaceContactTerm> terms;
  SurfaceContactSearch(p.mesh, p.surface_contacts[0], x, std::vector<char>(p.mesh.num_nodes(), 0)).active_terms(x, terms);
  *terms_seen = static_cast<int>(terms.size());
  std::vector<int> equations;
  for (const SurfaceContactTerm& t : terms)
    for (int a : {t.node, t.face[0], t.face[1], t.face[2]})
      for (int c = 0; c < 3; ++c) equations.push_back(as.equation(a, c));
  UpperMatrix K = as.pattern();
  if (!as.tangent(z, loads, K)) return 1e300;
  const Eigen::MatrixXd Kd = K.dense();
  double worst = 0.0, scale = 0.0;
  const double h = 1e-7;
  for (int j : equations) {
    Eigen::VectorXd zp = z, zm = z, Rp, Rm;
    zp[j] += h;
    zm[j] -= h;
    if (!as.residual(zp, loads, Rp) || !as.residual(zm, loads, Rm)) return 1e300;
    const Eigen::VectorXd fd = (Rp - Rm) / (2 * h);
    for (int i : equations) {
      worst = std::max(worst, std::abs(Kd(i, j) - fd[i]));
      scale = std::max(scale, std::abs(fd[i]));
    }
  }
  return worst / scale;
}
}  // namespace

TEST(FeSurfaceContact, TangentWithTheTrianglesTurningMatchesFiniteDifferences) {
  int terms = 0;
  const double exact = contact_tangent_error(true, &terms);
  EXPECT_GE(terms, 3);   // the pushed nodes are in contact
  EXPECT_LT(exact, 1e-5);
  // The slave-node approximation misses the master blocks by the turning of the triangles.
  const double slave_only = contact_tangent_error(false, &terms);
  EXPECT_GT(slave_only, 1e-3);
  std::printf("relative tangent error: exact %.2e, slave-node approximation %.2e\n", exact, slave_only);
}

// The penetration report searches its candidates within max_depth instead of the search radius.
// Against the wide search on the block and punch with every node moved at random by up to 0.05 mm
// and six of the block's top nodes pushed 0.07-0.32 mm up into the punch: the same largest depth
// and the same count of nodes in contact, with max_depth above all of the depths and below some.
TEST(FeSurfaceContact, PenetrationReportMatchesTheWideSearch) {
  for (double max_depth : {0.5, 0.2}) {
    Problem p = compression(true, 50.0);
    p.dirichlet.clear();
    p.surface_contacts[0].search_radius = 3.0;   // mm: every punch face is a wide candidate
    p.surface_contacts[0].max_depth = max_depth;
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(-0.05, 0.05);
    Eigen::Matrix3Xd x = p.mesh.nodes;
    for (int a = 0; a < p.mesh.num_nodes(); ++a) x.col(a) += Eigen::Vector3d(u(rng), u(rng), u(rng));
    int pushed = 0;
    for (int a : p.mesh.node_set("lower.zmax"))
      if (pushed < 6) x(2, a) += 0.07 + 0.05 * pushed++;
    std::vector<SurfaceContactTerm> wide;
    const std::vector<char> none(p.mesh.num_nodes(), 0);
    SurfaceContactSearch(p.mesh, p.surface_contacts[0], x, none).active_terms(x, wide);
    ASSERT_GE(wide.size(), 3u) << "max_depth " << max_depth;
    double deepest = 0.0;
    for (const SurfaceContactTerm& t : wide) deepest = std::max(deepest, t.depth);
    const SurfacePenetration report = max_surface_penetration(p, surface_contact_masters(p), x);
    EXPECT_EQ(report.nodes_in_contact, static_cast<int>(wide.size())) << "max_depth " << max_depth;
    EXPECT_EQ(report.depth, deepest) << "max_depth " << max_depth;
    EXPECT_EQ(report.contact, "block-on-punch");
    EXPECT_GT(deepest, 0.1);
  }
}
