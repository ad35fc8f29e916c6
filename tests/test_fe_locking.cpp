// Volumetric locking benchmark (issue 3, verification 4): Cook's membrane in plane strain of a
// nearly incompressible Mooney-Rivlin solid (k/μ ≈ 468, the muscle ratio of Table 2), clamped at
// x = 0, a dead shear traction on x = 48, against CalculiX (C3D10 elements from the same Tet4 mesh
// by edge midpoints, NLGEOM, *HYPERELASTIC MOONEY-RIVLIN with C10 = C1, C01 = C2, D1 = 2/k: the
// same energy as ours without fibres), and against CalculiX's plain C3D4 on our mesh, which locks.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <unistd.h>

#include "fe_backend/fe/mesh.hpp"
#include "fe_backend/fe/solver.hpp"
#include "tests/support/calculix.hpp"

namespace fe = prestretch::fe;
using Eigen::Vector3d;

namespace {

constexpr double kThickness = 10.0;   // mm
constexpr double kTraction = 0.003;   // MPa (N/mm²) in +y on the 16 mm × 10 mm loaded face

fe::MaterialParameters cook_material() {
  fe::MaterialParameters p = fe::MaterialParameters::tendon();   // C1 0.07, C2 0.007, k 72: k/μ 467.5
  p.C3 = 0.0;        // no fibres: pure Mooney-Rivlin + k/2 (J − 1)²
  p.sigma_max = 0.0;
  p.gamma = 0.0;
  return p;
}

// The trapezoid (0,0) (48,44) (48,60) (0,44), extruded over z ∈ [0, 10], from a box mesh of the
// unit cube by the bilinear map x = 48 ξ, y = 44 ξ + η (44 − 28 ξ).
fe::Mesh cook_mesh(int n_in_plane, int n_thickness) {
  fe::Mesh m = fe::box_mesh(Vector3d::Zero(), Vector3d::Ones(), n_in_plane, n_in_plane, n_thickness);
  for (int a = 0; a < m.num_nodes(); ++a) {
    const double xi = m.nodes(0, a), eta = m.nodes(1, a), zeta = m.nodes(2, a);
    m.nodes.col(a) = Vector3d(48.0 * xi, 44.0 * xi + eta * (44.0 - 28.0 * xi), kThickness * zeta);
  }
  fe::check_mesh(m);
  // The tip: the edge ξ = η = 1 (x = 48, y = 60).
  auto& all = m.node_sets["all"];
  for (int a = 0; a < m.num_nodes(); ++a) all.push_back(a);
  auto& tip = m.node_sets["tip"];
  for (int a = 0; a < m.num_nodes(); ++a)
    if (std::abs(m.nodes(0, a) - 48.0) < 1e-9 && std::abs(m.nodes(1, a) - 60.0) < 1e-9) tip.push_back(a);
  return m;
}

double mean_tip_uy(const fe::Mesh& m, const Eigen::Matrix3Xd& u) {
  double s = 0.0;
  for (int a : m.node_set("tip")) s += u(1, a);
  return s / m.node_set("tip").size();
}

struct OurResult {
  double tip = 0.0, seconds = 0.0;
  bool converged = false;
  std::string message;
  int tets = 0;
};

OurResult solve_cook(int n_in_plane, int n_thickness, bool plane_strain,
                     fe::VolumeAveraging averaging = fe::VolumeAveraging::nodal) {
  fe::Problem p;
  p.mesh = cook_mesh(n_in_plane, n_thickness);
  p.volume_averaging = averaging;
  fe::RegionSetup r;
  r.name = "solid";
  r.material = cook_material();
  p.regions = {r};
  fe::DirichletCondition clamp;
  clamp.node_set = "xmin";
  p.dirichlet = {clamp};
  if (plane_strain) {
    fe::DirichletCondition z;
    z.node_set = "all";
    z.fixed = {false, false, true};
    p.dirichlet.push_back(z);
  }
  fe::Traction t;
  t.face_set = "xmax";
  t.traction = Vector3d(0.0, kTraction, 0.0);
  p.tractions = {t};
  fe::LoadStep step;
  step.name = "shear";
  step.traction_scale = 1.0;
  step.increments = 5;
  p.steps = {step};
  fe::SolverOptions o;
  o.residual_tolerance = 1e-10;
  fe::State state;
  const fe::SolveSummary s = fe::solve(p, o, &state);
  OurResult out;
  out.converged = s.converged;
  out.message = s.message;
  out.seconds = s.wall_seconds;
  out.tets = p.mesh.num_tets();
  if (s.converged) out.tip = mean_tip_uy(p.mesh, state.displacement);
  return out;
}

double ccx_mean_tip(const prestretch::testing::CcxResult& r) {
  double s = 0.0;
  for (const auto& u : r.displacement) s += u[1];
  return s / r.displacement.size();
}

// Meshes: in-plane divisions of the unit square (one element layer, plane strain), 6 tets per hex.
constexpr int kSizes[3] = {24, 36, 48};

std::filesystem::path scratch(const std::string& name) {
  return std::filesystem::temp_directory_path() / ("prestretch_ccx_" + std::to_string(::getpid()) + "_" + name);
}

double calculix_tip(int n, bool quadratic) {
  const fe::Mesh mesh = cook_mesh(n, 1);
  const fe::MaterialParameters p = cook_material();
  prestretch::testing::CcxModel model;
  model.mesh = &mesh;
  model.C10 = p.C1;
  model.C01 = p.C2;
  model.D1 = 2.0 / p.k;
  model.clamped_nodes = mesh.node_set("xmin");
  model.loaded_faces = mesh.face_sets.at("xmax");
  model.traction = Vector3d(0.0, kTraction, 0.0);
  model.print_nodes = mesh.node_set("tip");
  model.fix_all_z = true;
  model.increments = 5;
  model.quadratic = quadratic;
  const auto dir = scratch(std::to_string(n) + (quadratic ? "q" : "l"));
  const auto r = prestretch::testing::run_ccx(model, dir);
  EXPECT_TRUE(r.ok) << r.message;
  std::filesystem::remove_all(dir);
  if (!r.ok) return std::nan("");
  const double tip = ccx_mean_tip(r);
  std::printf("CalculiX %s %2dx%2dx1 (%d elements, %d nodes): tip u_y = %.5f mm (%.1f s)\n",
              quadratic ? "C3D10" : "C3D4 ", n, n, r.elements, r.nodes, tip, r.seconds);
  return tip;
}


// The limit of t(h) = t∞ − C h^p through three values (Richardson extrapolation with the order
// p solved for by bisection); p is returned through `order`.
double richardson_limit(const double h[3], const double t[3], double* order) {
  auto mismatch = [&](double p) {
    return (t[1] - t[0]) / (std::pow(h[0], p) - std::pow(h[1], p)) -
           (t[2] - t[1]) / (std::pow(h[1], p) - std::pow(h[2], p));
  };
  double a = 0.2, b = 6.0;
  if (mismatch(a) * mismatch(b) > 0.0) return std::nan("");
  for (int i = 0; i < 100; ++i) {
    const double m = 0.5 * (a + b);
    (mismatch(a) * mismatch(m) <= 0.0 ? b : a) = m;
  }
  *order = 0.5 * (a + b);
  const double C = (t[1] - t[0]) / (std::pow(h[0], *order) - std::pow(h[1], *order));
  return t[2] + C * std::pow(h[2], *order);
}

// Issue 3, verification 4, for either volume averaging: three refinements converge monotonically,
// the coarsest within 5% of the finest; the converged value (Richardson limit) within 1% of
// CalculiX C3D10's limit from 4x4, 8x8 and 16x16 meshes; and the formulation does not lock: plain
// linear tets (CalculiX C3D4) on the coarsest mesh deflect far less.
void cook_convergence(fe::VolumeAveraging averaging) {
  const char* name = fe::to_string(averaging);
  double tips[3], h[3];
  for (int i = 0; i < 3; ++i) {
    const OurResult r = solve_cook(kSizes[i], 1, true, averaging);
    ASSERT_TRUE(r.converged) << r.message;
    tips[i] = r.tip;
    h[i] = 1.0 / kSizes[i];
    std::printf("Tet4 averaged %s volume %2dx%2dx1 (%5d tets): tip u_y = %.5f mm (%.1f s)\n", name,
                kSizes[i], kSizes[i], r.tets, r.tip, r.seconds);
  }
  EXPECT_LT(tips[0], tips[1]);
  EXPECT_LT(tips[1], tips[2]);
  EXPECT_NEAR(tips[0] / tips[2], 1.0, 0.05) << "coarsest " << tips[0] << " mm, finest " << tips[2] << " mm";
  double order = 0.0;
  const double limit = richardson_limit(h, tips, &order);
  std::printf("Tet4 averaged %s volume: Richardson limit %.5f mm, order %.2f\n", name, limit, order);
  // The corner singularity of Cook's membrane keeps linear elements below second order.
  EXPECT_GT(order, 0.8);
  EXPECT_LT(order, 2.5);
  if (!prestretch::testing::ccx_available()) GTEST_SKIP() << "ccx (Debian calculix-ccx) not installed";
  const int ccx_sizes[3] = {4, 8, 16};
  double ccx_tips[3], ccx_h[3], ccx_order = 0.0;
  for (int i = 0; i < 3; ++i) {
    ccx_tips[i] = calculix_tip(ccx_sizes[i], true);
    ccx_h[i] = 1.0 / ccx_sizes[i];
  }
  const double reference = richardson_limit(ccx_h, ccx_tips, &ccx_order);
  std::printf("CalculiX C3D10: Richardson limit %.5f mm, order %.2f\n", reference, ccx_order);
  EXPECT_NEAR(limit / reference, 1.0, 0.01) << "ours " << limit << " mm, CalculiX C3D10 " << reference << " mm";
  // Not only the extrapolation: the finest mesh itself is within 2% of CalculiX's limit.
  EXPECT_NEAR(tips[2] / reference, 1.0, 0.02) << "ours " << tips[2] << " mm, CalculiX C3D10 " << reference << " mm";
  const double locked = calculix_tip(kSizes[0], false);
  EXPECT_LT(locked, 0.6 * tips[0]) << "plain C3D4 " << locked << " mm vs ours " << tips[0] << " mm";
}

}  // namespace

TEST(FeLocking, CooksMembraneConvergesAndMatchesCalculix) { cook_convergence(fe::VolumeAveraging::nodal); }

TEST(FeLocking, CooksMembraneWithPatchVolumesConvergesAndMatchesCalculix) {
  cook_convergence(fe::VolumeAveraging::patch);
}
