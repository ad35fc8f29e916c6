// The Röhrle muscle-tendon law against independent references:
//  - S against 2 ∂W/∂C, with W written out here from the paper's energy (Mooney-Rivlin invariants
//    in closed form, fibre energy W_f(λ_C) = ∫ s(λ + ε) λ dλ by Gauss-Legendre quadrature of the
//    paper's scalar laws eqs. 4-5 re-typed here), by central finite differences;
//  - the tangent against central finite differences of S with respect to E (Voigt, engineering
//    shears), in every branch of the fibre law;
//  - closed-form values (S = 0 at C = I, S_act^ff(λ_opt) = σ_max / λ_opt², Table 2 parameters).
#include "fe_backend/fe/material.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace fe = prestretch::fe;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

constexpr std::array<std::array<int, 2>, 6> kVoigt{{{0, 0}, {1, 1}, {2, 2}, {0, 1}, {1, 2}, {0, 2}}};

// --- Independent scalar fibre laws (paper eqs. 4, 5) -------------------------------------------
double ref_passive(const fe::MaterialParameters& p, double l) {
  return l >= 1.0 ? p.C3 / (l * l) * (std::pow(l, p.C4) - 1.0) : 0.0;
}
double ref_active(const fe::MaterialParameters& p, double l) {
  const double dW = l <= p.lambda_opt ? p.dW_asc : p.dW_dsc;
  const double nu = l <= p.lambda_opt ? p.nu_asc : p.nu_dsc;
  return p.sigma_max / (l * l) * std::exp(-std::pow(std::abs((l / p.lambda_opt - 1.0) / dW), nu));
}

// 20-point Gauss-Legendre nodes/weights on [-1, 1] (Abramowitz & Stegun 25.4.30), computed by
// Newton on the Legendre polynomial so no table is needed.
struct Gauss20 {
  std::array<double, 20> x{}, w{};
  Gauss20() {
    const int n = 20;
    for (int i = 0; i < n; ++i) {
      double z = std::cos(M_PI * (i + 0.75) / (n + 0.5));
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = z;
        for (int k = 2; k <= n; ++k) {
          const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        const double dp = n * (z * p1 - p0) / (z * z - 1.0);
        const double dz = p1 / dp;
        z -= dz;
        if (std::abs(dz) < 1e-16) break;
      }
      double p0 = 1.0, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      const double dp = n * (z * p1 - p0) / (z * z - 1.0);
      x[i] = z;
      w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
  }
};

// ∫_a^b f, composite 20-point Gauss over panels of width <= 0.02, split at the given kinks.
template <class F>
double integrate(F f, double a, double b, std::vector<double> kinks) {
  static const Gauss20 g;
  double sign = 1.0;
  if (b < a) {
    std::swap(a, b);
    sign = -1.0;
  }
  std::vector<double> cuts{a};
  std::sort(kinks.begin(), kinks.end());
  for (double k : kinks)
    if (k > a && k < b) cuts.push_back(k);
  cuts.push_back(b);
  double sum = 0.0;
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    const double lo = cuts[c], hi = cuts[c + 1];
    const int panels = std::max(1, static_cast<int>(std::ceil((hi - lo) / 0.02)));
    const double h = (hi - lo) / panels;
    for (int q = 0; q < panels; ++q) {
      const double m = lo + (q + 0.5) * h;
      for (int i = 0; i < 20; ++i) sum += 0.5 * h * g.w[i] * f(m + 0.5 * h * g.x[i]);
    }
  }
  return sign * sum;
}

// W(C) of the whole law; volumetric term optional.
double ref_energy(const fe::MaterialParameters& p, const Matrix3d& C, const Vector3d& a0,
                  const fe::FibreLoad& load, bool with_volume) {
  const double I1 = C.trace();
  const double I2 = 0.5 * (I1 * I1 - (C * C).trace());
  const double I3 = C.determinant();
  const double J = std::sqrt(I3);
  double W = p.C1 * (I1 / std::cbrt(I3) - 3.0) + p.C2 * (I2 / std::pow(I3, 2.0 / 3.0) - 3.0);
  if (with_volume) W += 0.5 * p.k * (J - 1.0) * (J - 1.0);
  const double lC = std::sqrt(a0.dot(C * a0));
  const double eps = load.prestretch;
  // In the unstretched-fibre frame the law's S^ff is pushed to the mesh by ((λ + ε) / λ)².
  const bool unstretched = p.fibre_frame == fe::FibreStressFrame::unstretched;
  auto integrand = [&](double l) {
    const double push = unstretched ? (l + eps) * (l + eps) / (l * l) : 1.0;
    return push * (ref_passive(p, l + eps) + p.gamma * load.activation * ref_active(p, l + eps)) * l;
  };
  W += integrate(integrand, 1.0, lC, {1.0 - eps, p.lambda_opt - eps});
  return W;
}

// S = 2 ∂W/∂C by central differences over symmetric perturbations of C.
Matrix3d fd_stress(const fe::MaterialParameters& p, const Matrix3d& C, const Vector3d& a0,
                   const fe::FibreLoad& load, bool with_volume) {
  const double h = 1e-5;
  Matrix3d S;
  for (int i = 0; i < 3; ++i)
    for (int j = i; j < 3; ++j) {
      Matrix3d dC = Matrix3d::Zero();
      dC(i, j) = h;
      dC(j, i) = h;
      const double dW = ref_energy(p, C + dC, a0, load, with_volume) -
                        ref_energy(p, C - dC, a0, load, with_volume);
      // dW = ½ S : dC: S_ii h/2 on the diagonal, S_ij h off it.
      S(i, j) = S(j, i) = (i == j ? 2.0 : 1.0) * dW / (2.0 * h);
    }
  return S;
}

fe::StressTangent law(const fe::MaterialParameters& p, const Matrix3d& C, const Vector3d& a0,
                      const fe::FibreLoad& load, bool with_volume) {
  return with_volume ? fe::stress_tangent(p, C, a0, load)
                     : fe::deviatoric_stress_tangent(p, C, a0, load);
}

// ∂S/∂E column by column: δE_v = h e_b means δC_kl = δC_lk = h (shear) or δC_kk = 2h.
fe::Tangent6 fd_tangent(const fe::MaterialParameters& p, const Matrix3d& C, const Vector3d& a0,
                        const fe::FibreLoad& load, bool with_volume) {
  const double h = 1e-6;
  fe::Tangent6 T;
  for (int b = 0; b < 6; ++b) {
    const int k = kVoigt[b][0], l = kVoigt[b][1];
    Matrix3d dC = Matrix3d::Zero();
    if (k == l) {
      dC(k, k) = 2.0 * h;
    } else {
      dC(k, l) = h;
      dC(l, k) = h;
    }
    const Matrix3d dS = law(p, C + dC, a0, load, with_volume).S - law(p, C - dC, a0, load, with_volume).S;
    for (int a = 0; a < 6; ++a) T(a, b) = dS(kVoigt[a][0], kVoigt[a][1]) / (2.0 * h);
  }
  return T;
}

// A random F whose fibre stretch λ_C = |F a0| equals lambda_C: scale F a0 along itself.
Matrix3d random_F(std::mt19937_64& rng, const Vector3d& a0, double lambda_C, double amplitude = 0.15) {
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  Matrix3d F = Matrix3d::Identity();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) F(i, j) += u(rng);
  const Vector3d Fa = F * a0;
  F += (lambda_C / Fa.norm() - 1.0) * Fa * a0.transpose();
  return F;
}

Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vector3d v(n(rng), n(rng), n(rng));
  return v.normalized();
}

struct Case {
  std::string name;
  fe::MaterialParameters params;
  double lambda_s;    // target stretch seen by the fibre law
  double prestretch;
  double activation;
};

std::vector<Case> branch_cases() {
  const auto m = fe::MaterialParameters::muscle();
  const auto t = fe::MaterialParameters::tendon();
  const auto z = fe::MaterialParameters::transition();
  std::vector<Case> cases{
      {"muscle_compressed_fibre", m, 0.85, 0.0, 1.0},          // λ_s < 1: passive off, active on
      {"muscle_compressed_prestretched", m, 0.93, 0.05, 0.7},  // λ_s < 1 with ε_pre
      {"muscle_ascending", m, 1.12, 0.0, 1.0},
      {"muscle_ascending_prestretched", m, 1.22, 0.25, 1.0},   // λ_C < 1 but λ_s > 1
      {"muscle_descending", m, 1.42, 0.0, 1.0},
      {"muscle_descending_prestretched", m, 1.55, 0.3, 0.4},
      {"muscle_passive_only", m, 1.35, 0.1, 0.0},
      {"tendon_stretched", t, 1.08, 0.0, 1.0},                 // γ = 0: activation has no effect
      {"tendon_prestretched", t, 1.05, 0.04, 0.0},
      {"tendon_slack", t, 0.95, 0.0, 0.0},
      {"transition_ascending", z, 1.1, 0.05, 1.0},
      {"transition_descending", z, 1.38, 0.2, 1.0},
      {"transition_compressed", z, 0.9, 0.0, 1.0},
  };
  // Every branch again with the law taken in the fibre's unstretched frame.
  const std::size_t n = cases.size();
  for (std::size_t i = 0; i < n; ++i) {
    Case c = cases[i];
    c.name += "_unstretched_frame";
    c.params.fibre_frame = fe::FibreStressFrame::unstretched;
    cases.push_back(c);
  }
  return cases;
}

double max_abs(const Eigen::MatrixXd& A) { return A.cwiseAbs().maxCoeff(); }

}  // namespace

// The residual takes the stress from deviatoric_stress, the tangent from
// deviatoric_stress_tangent: the two must agree to the last bit, or a Newton iteration would see
// the residual of one law and the tangent of another (and the path would change with the split).
TEST(FeMaterial, StressAloneIsTheStressOfTheTangentBitForBit) {
  std::mt19937_64 rng(20261218);
  for (const Case& c : branch_cases())
    for (int trial = 0; trial < 8; ++trial) {
      const Vector3d a0 = random_unit(rng);
      const Matrix3d F = random_F(rng, a0, c.lambda_s - c.prestretch, 0.3);
      const Matrix3d C = F.transpose() * F;
      const fe::FibreLoad load{c.prestretch, c.activation};
      const Matrix3d S = fe::deviatoric_stress(c.params, C, a0, load);
      const Matrix3d S_tangent = fe::deviatoric_stress_tangent(c.params, C, a0, load).S;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          EXPECT_EQ(S(i, j), S_tangent(i, j)) << c.name << " trial " << trial << " (" << i << ", " << j << ")";
      EXPECT_GT(max_abs(S), 0.0) << c.name;
    }
}

TEST(FeMaterial, StressIsTwiceEnergyGradientInEveryBranch) {
  std::mt19937_64 rng(20240113);
  for (const Case& c : branch_cases()) {
    for (int trial = 0; trial < 4; ++trial) {
      const Vector3d a0 = random_unit(rng);
      const Matrix3d F = random_F(rng, a0, c.lambda_s - c.prestretch);
      const Matrix3d C = F.transpose() * F;
      const fe::FibreLoad load{c.prestretch, c.activation};
      for (bool with_volume : {false, true}) {
        const Matrix3d S = law(c.params, C, a0, load, with_volume).S;
        const Matrix3d S_ref = fd_stress(c.params, C, a0, load, with_volume);
        EXPECT_LE(max_abs(S - S_ref), 1e-7 * max_abs(S_ref) + 1e-13)
            << c.name << " trial " << trial << " volume " << with_volume << "\nS\n" << S << "\nref\n" << S_ref;
      }
      // The fibre terms alone (C1 = C2 = 0), so that they are not hidden by the matrix.
      fe::MaterialParameters fibre_only = c.params;
      fibre_only.C1 = fibre_only.C2 = 0.0;
      const Matrix3d S = fe::deviatoric_stress_tangent(fibre_only, C, a0, load).S;
      const Matrix3d S_ref = fd_stress(fibre_only, C, a0, load, false);
      EXPECT_LE(max_abs(S - S_ref), 1e-7 * max_abs(S_ref) + 1e-14) << c.name << " fibre only";
    }
  }
}

TEST(FeMaterial, TangentMatchesFiniteDifferencesInEveryBranch) {
  std::mt19937_64 rng(77);
  for (const Case& c : branch_cases()) {
    for (int trial = 0; trial < 4; ++trial) {
      const Vector3d a0 = random_unit(rng);
      const Matrix3d F = random_F(rng, a0, c.lambda_s - c.prestretch);
      const Matrix3d C = F.transpose() * F;
      const fe::FibreLoad load{c.prestretch, c.activation};
      for (bool with_volume : {false, true}) {
        const fe::Tangent6 T = law(c.params, C, a0, load, with_volume).tangent;
        const fe::Tangent6 T_ref = fd_tangent(c.params, C, a0, load, with_volume);
        EXPECT_LE(max_abs(T - T_ref), 1e-6 * max_abs(T_ref))
            << c.name << " trial " << trial << " volume " << with_volume << "\nT\n" << T << "\nref\n" << T_ref;
        EXPECT_LE(max_abs(T - T.transpose()), 1e-12 * max_abs(T)) << c.name << " symmetry";
      }
      fe::MaterialParameters fibre_only = c.params;
      fibre_only.C1 = fibre_only.C2 = 0.0;
      const fe::Tangent6 T = fe::deviatoric_stress_tangent(fibre_only, C, a0, load).tangent;
      const fe::Tangent6 T_ref = fd_tangent(fibre_only, C, a0, load, false);
      EXPECT_LE(max_abs(T - T_ref), 1e-6 * max_abs(T_ref) + 1e-14) << c.name << " fibre only";
    }
  }
}

TEST(FeMaterial, FibreStateReportsTheBranchValues) {
  std::mt19937_64 rng(5);
  for (const Case& c : branch_cases()) {
    const Vector3d a0 = random_unit(rng);
    const Matrix3d F = random_F(rng, a0, c.lambda_s - c.prestretch);
    const fe::FibreState s = fe::fibre_state(c.params, F.transpose() * F, a0, {c.prestretch, c.activation});
    EXPECT_NEAR(s.lambda_C, c.lambda_s - c.prestretch, 1e-14) << c.name;
    EXPECT_NEAR(s.lambda_s, c.lambda_s, 1e-14) << c.name;
    const double lC = c.lambda_s - c.prestretch;
    const double push =
        c.params.fibre_frame == fe::FibreStressFrame::unstretched ? c.lambda_s * c.lambda_s / (lC * lC) : 1.0;
    EXPECT_NEAR(s.S_passive, push * ref_passive(c.params, c.lambda_s), 1e-13 * (1 + std::abs(s.S_passive))) << c.name;
    EXPECT_NEAR(s.S_active, push * c.params.gamma * c.activation * ref_active(c.params, c.lambda_s), 1e-15) << c.name;
    EXPECT_NEAR(fe::fibre_stress(c.params, lC, {c.prestretch, c.activation}), s.S_passive + s.S_active,
                1e-13 * (1 + std::abs(s.S_passive))) << c.name;
    if (c.lambda_s < 1.0) EXPECT_EQ(s.S_passive, 0.0) << c.name;
  }
}

TEST(FeMaterial, StressFreeAtIdentityWithoutFibreTerms) {
  for (const auto& p : {fe::MaterialParameters::muscle(), fe::MaterialParameters::tendon(),
                        fe::MaterialParameters::transition()}) {
    const fe::StressTangent st = fe::stress_tangent(p, Matrix3d::Identity(), Vector3d::UnitX(), {});
    EXPECT_LE(max_abs(st.S), 1e-15);
    // Small-strain limit: ℂ = λ_L I⊗I + 2μ I⊙I with μ = 2 (C1 + C2), λ_L = k − 2μ/3.
    const double mu = 2.0 * (p.C1 + p.C2);
    const double passive_slope = p.C3 * p.C4;   // d/dλ of C3 (λ^C4 − 1)/λ² at λ = 1 (right limit)
    EXPECT_NEAR(st.tangent(0, 0), p.k + 4.0 / 3.0 * mu + passive_slope, 1e-12 * p.k);
    EXPECT_NEAR(st.tangent(1, 1), p.k + 4.0 / 3.0 * mu, 1e-12 * p.k);
    EXPECT_NEAR(st.tangent(0, 1), p.k - 2.0 / 3.0 * mu, 1e-12 * p.k);
    EXPECT_NEAR(st.tangent(3, 3), mu, 1e-12 * p.k);
  }
}

TEST(FeMaterial, ActiveStressAtOptimalStretch) {
  const auto p = fe::MaterialParameters::muscle();
  EXPECT_NEAR(fe::active_fibre_stress(p, 1.3), 0.3 / 1.69, 1e-15);
  EXPECT_NEAR(0.3 / 1.69, 0.178, 5e-4);
  // Through the tensor law: uniaxial fibre stretch 1.3 along e3 (λ_C = 1, ε_pre = 0.3).
  const Matrix3d C = Vector3d(1.0, 1.0, 1.0).asDiagonal();
  fe::MaterialParameters fibre_only = p;
  fibre_only.C1 = fibre_only.C2 = 0.0;
  fibre_only.C3 = 0.0;
  const auto st = fe::deviatoric_stress_tangent(fibre_only, C, Vector3d::UnitZ(), {0.3, 1.0});
  EXPECT_NEAR(st.S(2, 2), 0.3 / 1.69, 1e-15);
  EXPECT_NEAR(st.S(0, 0), 0.0, 1e-18);
  // Half activation halves it; γ = 0 switches it off.
  const auto half = fe::fibre_state(p, Matrix3d::Identity() * 1.69, Vector3d::UnitY(), {0.0, 0.5});
  EXPECT_NEAR(half.S_active, 0.5 * 0.3 / 1.69, 1e-15);
  const auto tendon = fe::fibre_state(fe::MaterialParameters::tendon(), Matrix3d::Identity() * 1.69,
                                      Vector3d::UnitY(), {0.0, 1.0});
  EXPECT_EQ(tendon.S_active, 0.0);
  // The ascending and descending limbs: at λ_opt (1 ± ΔW) the exponent is −1.
  EXPECT_NEAR(fe::active_fibre_stress(p, 1.3 * 0.85), 0.3 / std::pow(1.3 * 0.85, 2) * std::exp(-1.0), 1e-15);
  EXPECT_NEAR(fe::active_fibre_stress(p, 1.3 * 1.16), 0.3 / std::pow(1.3 * 1.16, 2) * std::exp(-1.0), 1e-15);
}

// σ_max is the Cauchy stress at λ_opt (paper, after eq. 5) only in the unstretched frame: there
// the Cauchy stress along the fibre, λ_C² S^ff / J of the fibre term, is λ_s² S^ff(λ_s) = σ_max
// however λ_s = 1.3 splits into stretch and pre-stretch; read in the mesh frame it is
// λ_C² · 0.3 / 1.69.
TEST(FeMaterial, UnstretchedFrameMakesSigmaMaxTheCauchyStressAtOptimalStretch) {
  fe::MaterialParameters fibre_only = fe::MaterialParameters::muscle();
  fibre_only.C1 = fibre_only.C2 = fibre_only.C3 = 0.0;
  for (double lC : {1.0, 1.1, 0.9}) {
    const double eps = 1.3 - lC;
    // Isochoric uniaxial stretch λ_C along e3: J = 1, so σ_33 = λ_C² S_33.
    const Matrix3d C = Vector3d(1.0 / lC, 1.0 / lC, lC * lC).asDiagonal();
    fibre_only.fibre_frame = fe::FibreStressFrame::mesh;
    const double S_mesh = fe::deviatoric_stress(fibre_only, C, Vector3d::UnitZ(), {eps, 1.0})(2, 2);
    EXPECT_NEAR(lC * lC * S_mesh, lC * lC * 0.3 / 1.69, 1e-15) << lC;
    fibre_only.fibre_frame = fe::FibreStressFrame::unstretched;
    const double S_fibre = fe::deviatoric_stress(fibre_only, C, Vector3d::UnitZ(), {eps, 1.0})(2, 2);
    EXPECT_NEAR(lC * lC * S_fibre, 0.3, 1e-14) << lC;
  }
  // Without pre-stretch the two frames coincide.
  fibre_only.C3 = 2e-5;
  const Matrix3d C = Vector3d(1.0, 1.0, 1.44).asDiagonal();
  fibre_only.fibre_frame = fe::FibreStressFrame::mesh;
  const auto a = fe::deviatoric_stress_tangent(fibre_only, C, Vector3d::UnitZ(), {0.0, 0.6});
  fibre_only.fibre_frame = fe::FibreStressFrame::unstretched;
  const auto b = fe::deviatoric_stress_tangent(fibre_only, C, Vector3d::UnitZ(), {0.0, 0.6});
  EXPECT_LE(max_abs(a.S - b.S), 1e-15);
  EXPECT_LE(max_abs(a.tangent - b.tangent), 1e-14);
}

TEST(FeMaterial, PassiveStressClosedForm) {
  const auto m = fe::MaterialParameters::muscle();
  EXPECT_EQ(fe::passive_fibre_stress(m, 0.99), 0.0);
  EXPECT_EQ(fe::passive_fibre_stress(m, 1.0), 0.0);
  EXPECT_NEAR(fe::passive_fibre_stress(m, 1.5), 2e-5 * (std::pow(1.5, 21) - 1.0) / 2.25, 1e-15);
  const auto t = fe::MaterialParameters::tendon();
  EXPECT_NEAR(fe::passive_fibre_stress(t, 1.05), 0.5 * (std::pow(1.05, 25) - 1.0) / (1.05 * 1.05), 1e-14);
}

TEST(FeMaterial, RigidRotationLeavesSUnchangedAndRotatesCauchy) {
  std::mt19937_64 rng(3);
  for (const Case& c : branch_cases()) {
    const Vector3d a0 = random_unit(rng);
    const Matrix3d F = random_F(rng, a0, c.lambda_s - c.prestretch);
    const Vector3d axis = random_unit(rng);
    const Matrix3d Q = Eigen::AngleAxisd(1.234, axis).toRotationMatrix();
    const Matrix3d F2 = Q * F;
    const fe::FibreLoad load{c.prestretch, c.activation};
    const auto s1 = fe::stress_tangent(c.params, F.transpose() * F, a0, load);
    const auto s2 = fe::stress_tangent(c.params, F2.transpose() * F2, a0, load);
    EXPECT_LE(max_abs(s1.S - s2.S), 1e-12 * max_abs(s1.S)) << c.name;
    EXPECT_LE(max_abs(s1.tangent - s2.tangent), 1e-11 * max_abs(s1.tangent)) << c.name;
    const Matrix3d sigma1 = F * s1.S * F.transpose() / F.determinant();
    const Matrix3d sigma2 = F2 * s2.S * F2.transpose() / F2.determinant();
    EXPECT_LE(max_abs(sigma2 - Q * sigma1 * Q.transpose()), 1e-12 * max_abs(sigma1)) << c.name;
  }
}

TEST(FeMaterial, VolumetricTermDerivatives) {
  for (double J : {0.7, 0.98, 1.0, 1.03, 1.4}) {
    const double k = 7.2, h = 1e-6;
    const fe::Volumetric v = fe::volumetric(k, J);
    EXPECT_NEAR(v.energy, 0.5 * k * (J - 1) * (J - 1), 1e-15);
    const double dU = (fe::volumetric(k, J + h).energy - fe::volumetric(k, J - h).energy) / (2 * h);
    const double d2U = (fe::volumetric(k, J + h).pressure - fe::volumetric(k, J - h).pressure) / (2 * h);
    EXPECT_NEAR(v.pressure, dU, 1e-8);
    EXPECT_NEAR(v.dpressure_dJ, d2U, 1e-7);
  }
}

TEST(FeMaterial, Table2ParameterSets) {
  const auto m = fe::MaterialParameters::muscle();
  EXPECT_EQ(m.C1, 7e-3);
  EXPECT_EQ(m.C2, 7e-4);
  EXPECT_EQ(m.k, 7.2);
  EXPECT_EQ(m.C3, 2e-5);
  EXPECT_EQ(m.C4, 21.0);
  EXPECT_EQ(m.sigma_max, 0.3);
  EXPECT_EQ(m.gamma, 1.0);
  const double ratio = m.k / (2 * (m.C1 + m.C2));
  EXPECT_NEAR(ratio, 467.5, 0.1);
  const auto t = fe::MaterialParameters::tendon();
  EXPECT_EQ(t.C1, 7e-2);
  EXPECT_EQ(t.C2, 7e-3);
  EXPECT_EQ(t.C3, 0.5);
  EXPECT_EQ(t.C4, 25.0);
  EXPECT_EQ(t.gamma, 0.0);
  EXPECT_NEAR(t.k, 72.0, 1e-12);
  const auto z = fe::MaterialParameters::transition();
  EXPECT_EQ(z.C1, 7e-2);
  EXPECT_EQ(z.C2, 7e-3);
  EXPECT_EQ(z.gamma, 0.04);
  EXPECT_NEAR(z.C3, 0.04 * 2e-5 + 0.96 * 0.5, 1e-15);   // eq. 6
  EXPECT_NEAR(z.C4, 0.04 * 21 + 0.96 * 25, 1e-13);
  EXPECT_NEAR(z.k, 72.0, 1e-12);
  EXPECT_NO_THROW(m.validate());
  EXPECT_NO_THROW(t.validate());
  EXPECT_NO_THROW(z.validate());
}

TEST(FeMaterial, ValidateNamesTheField) {
  auto expect_error = [](fe::MaterialParameters p, const std::string& field) {
    try {
      p.validate();
      ADD_FAILURE() << "no error for " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(" " + field + " "), std::string::npos) << e.what();
    }
  };
  auto p = fe::MaterialParameters::muscle();
  p.C1 = -1;
  expect_error(p, "C1");
  p = fe::MaterialParameters::muscle();
  p.k = 0;
  expect_error(p, "k");
  p = fe::MaterialParameters::muscle();
  p.C3 = std::nan("");
  expect_error(p, "C3");
  p = fe::MaterialParameters::muscle();
  p.lambda_opt = -1.3;
  expect_error(p, "lambda_opt");
  p = fe::MaterialParameters::muscle();
  p.gamma = 1.5;
  expect_error(p, "gamma");
  p = fe::MaterialParameters::muscle();
  p.nu_dsc = 0.5;
  expect_error(p, "nu_dsc");
  p = fe::MaterialParameters::muscle();
  p.dW_asc = std::numeric_limits<double>::infinity();
  expect_error(p, "dW_asc");
}
