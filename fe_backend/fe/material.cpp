// The Röhrle muscle-tendon law (paper eqs. 2-6, Table 2; DESIGN.md "The embedded FE model").
//
// Notation: C right Cauchy-Green tensor, I1 = tr C, I2 = ((tr C)^2 - tr C^2)/2, I3 = det C,
// J = sqrt(I3), M = a0 ⊗ a0, λ_C = sqrt(M : C), λ_s = λ_C + ε_pre.
// Tangents are ℂ = 2 ∂S/∂C in the Voigt convention of material.hpp: ℂ_ab = ℂ_ijkl with
// a = (ij), b = (kl) in the order (11, 22, 33, 12, 23, 13); it acts on engineering shear strains.
#include "fe_backend/fe/material.hpp"

#include <array>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace prestretch::fe {
namespace {

constexpr std::array<std::array<int, 2>, 6> kVoigt{{{0, 0}, {1, 1}, {2, 2}, {0, 1}, {1, 2}, {0, 2}}};

// (A ⊗ B)_ijkl = A_ij B_kl in Voigt form.
Tangent6 outer(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  Tangent6 T;
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b)
      T(a, b) = A(kVoigt[a][0], kVoigt[a][1]) * B(kVoigt[b][0], kVoigt[b][1]);
  return T;
}

// (A ⊙ A)_ijkl = (A_ik A_jl + A_il A_jk) / 2 for symmetric A; -∂A⁻¹/∂A = A⁻¹ ⊙ A⁻¹ and
// ∂C/∂C = I ⊙ I (the symmetric fourth-order identity).
Tangent6 sym_product(const Eigen::Matrix3d& A) {
  Tangent6 T;
  for (int a = 0; a < 6; ++a) {
    const int i = kVoigt[a][0], j = kVoigt[a][1];
    for (int b = 0; b < 6; ++b) {
      const int k = kVoigt[b][0], l = kVoigt[b][1];
      T(a, b) = 0.5 * (A(i, k) * A(j, l) + A(i, l) * A(j, k));
    }
  }
  return T;
}

double fibre_stretch(const Eigen::Matrix3d& C, const Eigen::Vector3d& a0) {
  return std::sqrt(a0.dot(C * a0));
}

// The push-forward of S^ff from the fibre's unstretched configuration to the mesh's, (λ_s/λ_C)²
// (material.hpp), and its derivative in λ_C at fixed ε_pre: −2 ε_pre λ_s / λ_C³.
double frame_factor(const MaterialParameters& p, double lC, double ls) {
  if (p.fibre_frame == FibreStressFrame::mesh) return 1.0;
  const double q = ls / lC;
  return q * q;
}
double frame_factor_slope(const MaterialParameters& p, double lC, double ls) {
  if (p.fibre_frame == FibreStressFrame::mesh) return 0.0;
  return -2.0 * (ls - lC) * ls / (lC * lC * lC);
}

// d/dλ_s of the scalar passive law C3 (λ^C4 - 1) / λ^2 (λ >= 1).
double passive_fibre_slope(const MaterialParameters& p, double l) {
  if (l < 1.0) return 0.0;
  return p.C3 * (p.C4 * std::pow(l, p.C4 - 3.0) - 2.0 * (std::pow(l, p.C4) - 1.0) / (l * l * l));
}

// d/dλ_s of σ_max / λ^2 exp(-|(λ/λ_opt - 1)/ΔW|^ν).
double active_fibre_slope(const MaterialParameters& p, double l) {
  const bool ascending = l <= p.lambda_opt;
  const double dW = ascending ? p.dW_asc : p.dW_dsc;
  const double nu = ascending ? p.nu_asc : p.nu_dsc;
  const double x = (l / p.lambda_opt - 1.0) / dW;
  const double ax = std::abs(x);
  const double f = std::exp(-std::pow(ax, nu));
  // dg/dλ for g = |x|^ν: ν |x|^(ν-1) sign(x) / (ΔW λ_opt); zero at x = 0 for ν > 1.
  const double dg = ax > 0.0 ? nu * std::pow(ax, nu - 1.0) * (x > 0 ? 1.0 : -1.0) / (dW * p.lambda_opt)
                             : 0.0;
  return p.sigma_max * f * (-2.0 / (l * l * l) - dg / (l * l));
}

void require(bool ok, const char* field, double value, const char* what) {
  if (ok) return;
  std::ostringstream os;
  os << "material parameter " << field << " = " << value << ": must be " << what;
  throw std::invalid_argument(os.str());
}

}  // namespace

const char* to_string(FibreStressFrame frame) {
  return frame == FibreStressFrame::mesh ? "mesh" : "unstretched";
}

std::optional<FibreStressFrame> parse_fibre_frame(std::string_view name) {
  if (name == "mesh") return FibreStressFrame::mesh;
  if (name == "unstretched") return FibreStressFrame::unstretched;
  return std::nullopt;
}

MaterialParameters MaterialParameters::muscle() { return MaterialParameters{}; }

MaterialParameters MaterialParameters::tendon() {
  const MaterialParameters m = muscle();
  MaterialParameters t = m;
  t.C1 = 7e-2;
  t.C2 = 7e-3;
  t.C3 = 0.5;
  t.C4 = 25.0;
  t.gamma = 0.0;
  // Table 2 gives k for muscle only; keep the muscle's k/μ ratio, μ = 2 (C1 + C2).
  t.k = m.k / (2.0 * (m.C1 + m.C2)) * (2.0 * (t.C1 + t.C2));
  return t;
}

MaterialParameters MaterialParameters::transition() {
  const MaterialParameters m = muscle();
  const MaterialParameters t = tendon();
  MaterialParameters z = t;
  z.C1 = 7e-2;
  z.C2 = 7e-3;
  z.gamma = 0.04;
  // Paper eq. 6: linear interpolation between muscle and tendon with the volume fraction γ.
  z.C3 = z.gamma * m.C3 + (1.0 - z.gamma) * t.C3;
  z.C4 = z.gamma * m.C4 + (1.0 - z.gamma) * t.C4;
  z.k = m.k / (2.0 * (m.C1 + m.C2)) * (2.0 * (z.C1 + z.C2));
  return z;
}

void MaterialParameters::validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  auto non_negative = [](double v) { return std::isfinite(v) && v >= 0.0; };
  require(positive(C1), "C1", C1, "positive and finite");
  require(non_negative(C2), "C2", C2, "non-negative and finite");
  require(positive(k), "k", k, "positive and finite");
  require(non_negative(C3), "C3", C3, "non-negative and finite");
  require(positive(C4), "C4", C4, "positive and finite");
  require(non_negative(sigma_max), "sigma_max", sigma_max, "non-negative and finite");
  require(positive(lambda_opt), "lambda_opt", lambda_opt, "positive and finite");
  require(positive(dW_asc), "dW_asc", dW_asc, "positive and finite");
  require(positive(dW_dsc), "dW_dsc", dW_dsc, "positive and finite");
  // ν >= 1 keeps the active stress continuously differentiable away from λ_opt and the
  // tangent bounded at λ_opt.
  require(std::isfinite(nu_asc) && nu_asc >= 1.0, "nu_asc", nu_asc, ">= 1 and finite");
  require(std::isfinite(nu_dsc) && nu_dsc >= 1.0, "nu_dsc", nu_dsc, ">= 1 and finite");
  require(std::isfinite(gamma) && gamma >= 0.0 && gamma <= 1.0, "gamma", gamma, "in [0, 1]");
}

double passive_fibre_stress(const MaterialParameters& p, double l) {
  if (l < 1.0) return 0.0;
  return p.C3 * (std::pow(l, p.C4) - 1.0) / (l * l);
}

double active_fibre_stress(const MaterialParameters& p, double l) {
  const bool ascending = l <= p.lambda_opt;
  const double dW = ascending ? p.dW_asc : p.dW_dsc;
  const double nu = ascending ? p.nu_asc : p.nu_dsc;
  const double x = (l / p.lambda_opt - 1.0) / dW;
  return p.sigma_max / (l * l) * std::exp(-std::pow(std::abs(x), nu));
}

FibreState fibre_state(const MaterialParameters& p, const Eigen::Matrix3d& C,
                       const Eigen::Vector3d& a0, const FibreLoad& load) {
  FibreState s;
  s.lambda_C = fibre_stretch(C, a0);
  s.lambda_s = s.lambda_C + load.prestretch;
  const double frame = frame_factor(p, s.lambda_C, s.lambda_s);
  s.S_passive = frame * passive_fibre_stress(p, s.lambda_s);
  s.S_active = frame * p.gamma * load.activation * active_fibre_stress(p, s.lambda_s);
  return s;
}

namespace {

// The isochoric Mooney–Rivlin stress in the form of paper eqs. 3-4 (Crisfield 1997):
// S_iso = B1 I + B2 C + B3 C⁻¹, with what its tangent needs as well.
struct Isochoric {
  Eigen::Matrix3d Ci;
  double I1, I2, q1, q2;   // q1 = I3^(-1/3), q2 = I3^(-2/3)
  double B1, B2, B3;
  Isochoric(const MaterialParameters& p, const Eigen::Matrix3d& C) : Ci(C.inverse()) {
    I1 = C.trace();
    I2 = 0.5 * (I1 * I1 - (C * C).trace());
    q1 = std::pow(C.determinant(), -1.0 / 3.0);
    q2 = q1 * q1;
    B1 = 2.0 * p.C1 * q1 + 2.0 * p.C2 * q2 * I1;
    B2 = -2.0 * p.C2 * q2;
    B3 = -2.0 / 3.0 * p.C1 * q1 * I1 - 4.0 / 3.0 * p.C2 * q2 * I2;
  }
  Eigen::Matrix3d stress(const Eigen::Matrix3d& C) const {
    return B1 * Eigen::Matrix3d::Identity() + B2 * C + B3 * Ci;
  }
};

// The law's own scalar s(λ_s) (passive + γ α active), before the frame factor.
double fibre_scalar(const MaterialParameters& p, double ls, double ga) {
  double s = passive_fibre_stress(p, ls);
  if (ga != 0.0) s += ga * active_fibre_stress(p, ls);
  return s;
}

}  // namespace

double fibre_stress(const MaterialParameters& p, double lambda_C, const FibreLoad& load) {
  const double ls = lambda_C + load.prestretch;
  return frame_factor(p, lambda_C, ls) * fibre_scalar(p, ls, p.gamma * load.activation);
}

Eigen::Matrix3d deviatoric_stress(const MaterialParameters& p, const Eigen::Matrix3d& C,
                                  const Eigen::Vector3d& a0, const FibreLoad& load) {
  Eigen::Matrix3d S = Isochoric(p, C).stress(C);
  const double s = fibre_stress(p, fibre_stretch(C, a0), load);
  if (s != 0.0) {
    const Eigen::Matrix3d M = a0 * a0.transpose();   // formed first, as in the tangent's S
    S += s * M;
  }
  return S;
}

StressTangent deviatoric_stress_tangent(const MaterialParameters& p, const Eigen::Matrix3d& C,
                                        const Eigen::Vector3d& a0, const FibreLoad& load) {
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const Isochoric iso(p, C);
  const Eigen::Matrix3d& Ci = iso.Ci;
  const double I1 = iso.I1, I2 = iso.I2, q1 = iso.q1, q2 = iso.q2;

  // Derivatives of B1..B3 with ∂I1/∂C = I, ∂I2/∂C = I1 I - C, ∂I3/∂C = I3 C⁻¹,
  // ∂I3^a/∂C = a I3^a C⁻¹.
  const Eigen::Matrix3d dB1 = -2.0 / 3.0 * p.C1 * q1 * Ci + 2.0 * p.C2 * q2 * (I - 2.0 / 3.0 * I1 * Ci);
  const Eigen::Matrix3d dB2 = 4.0 / 3.0 * p.C2 * q2 * Ci;
  const Eigen::Matrix3d dB3 = -2.0 / 3.0 * p.C1 * q1 * (I - I1 / 3.0 * Ci) -
                              4.0 / 3.0 * p.C2 * q2 * (I1 * I - C - 2.0 / 3.0 * I2 * Ci);

  StressTangent out;
  out.S = iso.stress(C);
  // ℂ = 2 ∂S/∂C = 2 (I ⊗ ∂B1 + C ⊗ ∂B2 + C⁻¹ ⊗ ∂B3) + 2 B2 I⊙I − 2 B3 C⁻¹⊙C⁻¹.
  out.tangent = 2.0 * (outer(I, dB1) + outer(C, dB2) + outer(Ci, dB3)) + 2.0 * iso.B2 * sym_product(I) -
                2.0 * iso.B3 * sym_product(Ci);

  // Fibre terms S_f = s_m(λ_C) M, s_m = h s(λ_s) with h the frame factor, and
  // ∂λ_C/∂C = M / (2 λ_C): ℂ_f = s_m'(λ_C) / λ_C M ⊗ M, s_m' = h' s + h s'.
  const double lC = fibre_stretch(C, a0);
  const double ls = lC + load.prestretch;
  const double ga = p.gamma * load.activation;
  const double raw = fibre_scalar(p, ls, ga);
  const double h = frame_factor(p, lC, ls);
  const double s = h * raw;   // fibre_stress(p, lC, load), the same operations bit for bit
  double ds = passive_fibre_slope(p, ls);
  if (ga != 0.0) ds += ga * active_fibre_slope(p, ls);
  ds = frame_factor_slope(p, lC, ls) * raw + h * ds;
  if (s != 0.0 || ds != 0.0) {
    const Eigen::Matrix3d M = a0 * a0.transpose();
    out.S += s * M;
    out.tangent += ds / lC * outer(M, M);
  }
  return out;
}

Volumetric volumetric(double k, double J) {
  return Volumetric{0.5 * k * (J - 1.0) * (J - 1.0), k * (J - 1.0), k};
}

StressTangent stress_tangent(const MaterialParameters& p, const Eigen::Matrix3d& C,
                             const Eigen::Vector3d& a0, const FibreLoad& load) {
  StressTangent out = deviatoric_stress_tangent(p, C, a0, load);
  const Eigen::Matrix3d Ci = C.inverse();
  const double J = std::sqrt(C.determinant());
  const Volumetric v = volumetric(p.k, J);
  // S_vol = p J C⁻¹ (p = dU/dJ); ℂ_vol = J (p + J dp/dJ) C⁻¹ ⊗ C⁻¹ − 2 J p C⁻¹ ⊙ C⁻¹.
  out.S += v.pressure * J * Ci;
  out.tangent += J * (v.pressure + J * v.dpressure_dJ) * outer(Ci, Ci) -
                 2.0 * J * v.pressure * sym_product(Ci);
  return out;
}

}  // namespace prestretch::fe
