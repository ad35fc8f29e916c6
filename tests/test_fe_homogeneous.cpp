// Homogeneous states of a box solved with the FE solver against the 1-D (principal-stretch)
// solutions of the same law (fe/fibre_reference.hpp): uniaxial tension along and across the
// fibre, and the free contraction of an activated, pre-stretched block. A Tet4 mesh represents
// a homogeneous deformation exactly (and the averaged nodal volumes equal the element volumes),
// so the FE solution must match to the solver tolerance: ≤ 1e-6 relative.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fe_backend/fe/fibre_reference.hpp"
#include "fe_backend/fe/mesh.hpp"
#include "fe_backend/fe/solver.hpp"

namespace fe = prestretch::fe;
using Eigen::Vector3d;

namespace {

const Vector3d kSize(10.0, 10.0, 20.0);   // mm; the fibre runs along z

// Box with its interior nodes moved so that no element is regular (a patch-test mesh).
fe::Mesh distorted_box() {
  fe::Mesh m = fe::box_mesh(Vector3d::Zero(), kSize, 3, 3, 4);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  for (int a = 0; a < m.num_nodes(); ++a) {
    bool boundary = false;
    for (int c = 0; c < 3; ++c)
      boundary = boundary || m.nodes(c, a) < 1e-12 || m.nodes(c, a) > kSize[c] - 1e-12;
    if (!boundary)
      for (int c = 0; c < 3; ++c) m.nodes(c, a) += u(rng);
  }
  fe::check_mesh(m);
  return m;
}

// Symmetry planes xmin (u_x = 0), ymin (u_y = 0), zmin (u_z = 0): no rigid motion, free lateral
// contraction. `pulled` (0 = x, 2 = z, -1 = none) gets u = (λ − 1) L on its max face.
fe::Problem box_problem(const fe::MaterialParameters& mat, int pulled, double lambda, const fe::FibreLoad& load) {
  fe::Problem p;
  p.mesh = distorted_box();
  fe::RegionSetup r;
  r.name = "solid";
  r.material = mat;
  r.fibre = Vector3d::UnitZ();
  p.regions = {r};
  const char* mins[3] = {"xmin", "ymin", "zmin"};
  for (int c = 0; c < 3; ++c) {
    fe::DirichletCondition d;
    d.node_set = mins[c];
    d.fixed = {c == 0, c == 1, c == 2};
    p.dirichlet.push_back(d);
  }
  if (pulled >= 0) {
    fe::DirichletCondition d;
    d.node_set = pulled == 0 ? "xmax" : "zmax";
    d.fixed = {pulled == 0, false, pulled == 2};
    d.displacement = Vector3d::Zero();
    d.displacement[pulled] = (lambda - 1.0) * kSize[pulled];
    p.dirichlet.push_back(d);
  }
  fe::LoadStep step;
  step.name = "load";
  step.displacement_scale = 1.0;
  step.fibre["solid"] = load;
  step.increments = 5;
  p.steps = {step};
  return p;
}

struct Outcome {
  fe::SolveSummary summary;
  fe::State state;
};

Outcome solve(const fe::Problem& p) {
  fe::SolverOptions o;
  o.residual_tolerance = 1e-11;
  o.absolute_residual_tolerance = 1e-13;
  Outcome out;
  out.summary = fe::solve(p, o, &out.state);
  return out;
}

// Max over nodes of |u − (diag(λ) − I) X|, relative to the largest displacement.
double displacement_error(const fe::Problem& p, const fe::State& s, const Vector3d& stretch) {
  double err = 0.0, scale = 0.0;
  for (int a = 0; a < p.mesh.num_nodes(); ++a) {
    const Vector3d X = p.mesh.nodes.col(a);
    const Vector3d u_ref = (stretch.array() - 1.0).matrix().cwiseProduct(X);
    err = std::max(err, (s.displacement.col(a) - u_ref).cwiseAbs().maxCoeff());
    scale = std::max(scale, u_ref.cwiseAbs().maxCoeff());
  }
  return err / scale;
}

}  // namespace

TEST(FeHomogeneous, UniaxialTensionAlongTheFibre) {
  struct Case {
    const char* name;
    fe::MaterialParameters mat;
    double lambda;
    fe::FibreLoad load;
  };
  const Case cases[] = {
      {"muscle, active ascending limb, pre-stretched", fe::MaterialParameters::muscle(), 1.15, {0.05, 0.5}},
      {"muscle, passive only", fe::MaterialParameters::muscle(), 1.25, {0.0, 0.0}},
      {"tendon", fe::MaterialParameters::tendon(), 1.04, {0.0, 0.0}},
      {"transition, active", fe::MaterialParameters::transition(), 1.03, {0.02, 1.0}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fe::PrincipalState ref = fe::uniaxial_along_fibre(c.mat, c.load, c.lambda);
    ASSERT_NEAR(ref.S(0, 0), 0.0, 1e-13);
    const fe::Problem p = box_problem(c.mat, 2, c.lambda, c.load);
    const Outcome out = solve(p);
    ASSERT_TRUE(out.summary.converged) << out.summary.message;
    EXPECT_LE(displacement_error(p, out.state, ref.stretch), 1e-6) << "reference lateral stretch " << ref.stretch[0];
    const double force = ref.P(2, 2) * kSize[0] * kSize[1];   // N, nominal stress × reference area
    const double fe_force = out.summary.steps.back().reaction_force.at("zmax")[2];
    EXPECT_NEAR(fe_force / force, 1.0, 1e-6) << "FE " << fe_force << " N, reference " << force << " N";
  }
}

TEST(FeHomogeneous, UniaxialTensionAcrossTheFibre) {
  const auto mat = fe::MaterialParameters::muscle();
  for (const fe::FibreLoad load : {fe::FibreLoad{0.0, 0.0}, fe::FibreLoad{0.3, 1.0}}) {
    const double lambda = 1.2;
    const fe::PrincipalState ref = fe::uniaxial_across_fibre(mat, load, lambda);
    if (load.activation == 0.0) {
      // The slack fibre (λ_s < 1) carries nothing: the lateral response is isotropic.
      EXPECT_LT(ref.stretch[2] + load.prestretch, 1.0);
      EXPECT_NEAR(ref.stretch[1], ref.stretch[2], 1e-12);
    } else {
      // The active fibre shortens far more than the other lateral axis, which widens.
      EXPECT_LT(ref.stretch[2], 0.8);
      EXPECT_GT(ref.stretch[1], 1.0);
    }
    const fe::Problem p = box_problem(mat, 0, lambda, load);
    const Outcome out = solve(p);
    ASSERT_TRUE(out.summary.converged) << out.summary.message;
    EXPECT_LE(displacement_error(p, out.state, ref.stretch), 1e-6)
        << "reference stretches " << ref.stretch.transpose();
    const double force = ref.P(0, 0) * kSize[1] * kSize[2];
    EXPECT_NEAR(out.summary.steps.back().reaction_force.at("xmax")[0] / force, 1.0, 1e-6);
  }
}

TEST(FeHomogeneous, FreeActiveContractionOfAPrestretchedBlock) {
  const auto mat = fe::MaterialParameters::muscle();
  const fe::FibreLoad load{0.2, 1.0};
  const fe::PrincipalState ref = fe::free_contraction(mat, load);
  // The fibres shorten, the cross-section widens, the volume is nearly kept (k/μ ≈ 468).
  EXPECT_LT(ref.stretch[2], 0.97);
  EXPECT_GT(ref.stretch[0], 1.0);
  EXPECT_NEAR(ref.stretch[0], ref.stretch[1], 1e-12);
  EXPECT_NEAR(ref.stretch.prod(), 1.0, 1e-2);
  const fe::Problem p = box_problem(mat, -1, 1.0, load);
  const Outcome out = solve(p);
  ASSERT_TRUE(out.summary.converged) << out.summary.message;
  EXPECT_LE(displacement_error(p, out.state, ref.stretch), 1e-6) << "reference stretches " << ref.stretch.transpose();
}

TEST(FeHomogeneous, ReferenceSolverSatisfiesTheEquations) {
  // The 1-D references themselves: traction-free axes have S_ii = 0; uniaxial along the fibre
  // of the isotropic part alone (C3 = σ_max = 0) is transversely isotropic with J ≈ 1.
  auto mat = fe::MaterialParameters::muscle();
  const auto a = fe::uniaxial_along_fibre(mat, {0.1, 0.7}, 1.1);
  EXPECT_LE(std::abs(a.S(0, 0)) + std::abs(a.S(1, 1)), 1e-13);
  EXPECT_NEAR(a.stretch[0], a.stretch[1], 1e-14);
  const auto b = fe::uniaxial_across_fibre(mat, {0.1, 0.7}, 1.1);
  EXPECT_LE(std::abs(b.S(1, 1)) + std::abs(b.S(2, 2)), 1e-13);
  // Neo-Hookean limit (C2 = 0, no fibres): σ = μ J^(-5/3) dev(b) + k (J − 1) I, so with σ_11 = 0
  // the axial Cauchy stress is σ_33 = μ J^(-5/3) (λ² − λ_t²) for the solved λ_t.
  mat.C2 = 0.0;
  mat.C3 = 0.0;
  const auto c = fe::uniaxial_along_fibre(mat, {0.0, 0.0}, 1.3);
  const double J = c.stretch.prod(), lt = c.stretch[0], mu = 2.0 * mat.C1;
  EXPECT_NEAR(c.cauchy()[2], mu * std::pow(J, -5.0 / 3.0) * (1.3 * 1.3 - lt * lt), 1e-12);
  EXPECT_NEAR(c.cauchy()[0], 0.0, 1e-13);
}

TEST(FeHomogeneous, FullyActiveMuscleSoftensAlongTheFibre) {
  // The fibre-direction stiffness dP/dλ of a fully active muscle (α = 1, ε_pre = 0) under
  // uniaxial stretch along the fibre: from the tensor law (the 1-D reference, lateral stretches
  // solved, nearly incompressible) and from the incompressible closed form of docs/arm.md
  // ("Why the active steps fail")
  //   P(λ) = 2 (λ − λ⁻²)(C1 + C2/λ) + λ [S_pas(λ) + α σ_max f(λ) / λ²],
  // both by central differences. Where the slope is negative the homogeneous state of a bar is
  // unstable (it necks along the fibre): the band λ_s ≈ 1.30–1.53 that the spindle's ends and
  // the arm's extensors reach (docs/fe.md §8).
  const auto mat = fe::MaterialParameters::muscle();
  const fe::FibreLoad load{0.0, 1.0};
  const auto tensor_P = [&](double l) { return fe::uniaxial_along_fibre(mat, load, l).P(2, 2); };
  const auto closed_form_P = [&](double l) {
    return 2.0 * (l - 1.0 / (l * l)) * (mat.C1 + mat.C2 / l) +
           l * (fe::passive_fibre_stress(mat, l) + load.activation * fe::active_fibre_stress(mat, l));
  };
  const auto slope = [](const auto& P, double l) {
    const double h = 1e-5;
    return (P(l + h) - P(l - h)) / (2.0 * h);
  };
  struct Point {
    double lambda_s, dP_dlambda;   // the table of docs/arm.md, MPa
  };
  const Point table[] = {{1.00, 0.46}, {1.10, 0.96}, {1.20, 0.90},  {1.26, 0.36},
                         {1.30, -0.09}, {1.36, -0.01}, {1.40, -0.04}, {1.46, -0.86},
                         {1.50, -1.30}, {1.54, 0.39}, {1.60, 3.04}};
  for (const Point& p : table) {
    SCOPED_TRACE(p.lambda_s);
    const double closed_form = slope(closed_form_P, p.lambda_s);
    EXPECT_NEAR(closed_form, p.dP_dlambda, 0.006);
    // Near incompressibility (k/μ ≈ 468) changes the lateral stretches by O(μ/k): the slopes
    // agree to about 1e-4 MPa.
    EXPECT_NEAR(slope(tensor_P, p.lambda_s), closed_form, 1e-3);
  }
  // The unstable band: negative slope from λ_opt through the descending limb, positive on both
  // sides of it.
  EXPECT_GT(slope(tensor_P, 1.29), 0.0);
  for (double l = 1.31; l < 1.525; l += 0.02) EXPECT_LT(slope(tensor_P, l), 0.0) << "λ_s " << l;
  EXPECT_GT(slope(tensor_P, 1.54), 0.0);
  // Passive (α = 0) the law is stable throughout.
  const auto passive_P = [&](double l) { return fe::uniaxial_along_fibre(mat, {0.0, 0.0}, l).P(2, 2); };
  for (double l = 1.05; l < 1.625; l += 0.05) EXPECT_GT(slope(passive_P, l), 0.0) << "λ_s " << l;
}
