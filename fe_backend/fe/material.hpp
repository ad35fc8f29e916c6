#pragma once
// The fibre-reinforced, quasi-incompressible muscle-tendon law of Röhrle et al. as used in the
// paper (eqs. 2-6, Table 2), written as second Piola-Kirchhoff stress S and material tangent
// ℂ = 2 ∂S/∂C.
//
//   W = C1 (Ī1 - 3) + C2 (Ī2 - 3)                  isochoric Mooney-Rivlin (Crisfield 1997)
//     + k/2 (J - 1)^2                               volumetric, S_vol = k (J - 1) J C^-1
//     + W_pas(λ_C) + γ α W_act(λ_C)                 fibre terms, λ_C = sqrt(a0 · C a0)
//   S_pas = C3 (λ_s^C4 - 1) / λ_s^2 M  for λ_s >= 1, else 0          (paper eq. 4, exponent C4)
//   S_act = σ_max / λ_s^2 exp(-|(λ_s/λ_opt - 1)/ΔW|^ν) M             (paper eq. 5)
//   λ_s = λ_C + ε_pre (paper eq. 9: the design pre-stretch is an offset on the current stretch)
//
// Which configuration S^ff(λ_s) of eqs. 4-5 belongs to is a choice (FibreStressFrame): read
// literally it is the stress of the meshed configuration, so the Cauchy stress along a fibre at
// λ_C = 1 is S^ff itself (0.178 MPa at λ_s = λ_opt); taken in the fibre's own unstretched
// configuration, it is pushed to the mesh's by (λ_s/λ_C)², and the Cauchy stress along the fibre is
// λ_s² S^ff(λ_s): σ_max at λ_opt, as the paper (after eq. 5) and DESIGN.md define σ_max.
//
// Every fibre term depends on λ_C alone, so the law has a potential and ℂ is symmetric.
// Units: MPa.
#include <optional>
#include <string_view>

#include <Eigen/Dense>

namespace prestretch::fe {

// The configuration the fibre law's second Piola-Kirchhoff stress S^ff(λ_s) refers to.
enum class FibreStressFrame {
  mesh,          // the meshed (reference) configuration: S_f = S^ff(λ_s) M
  unstretched,   // the fibre's stress-free configuration: S_f = (λ_s / λ_C)² S^ff(λ_s) M
};

const char* to_string(FibreStressFrame frame);                         // "mesh", "unstretched"
std::optional<FibreStressFrame> parse_fibre_frame(std::string_view name);

struct MaterialParameters {
  double C1 = 7e-3;          // MPa
  double C2 = 7e-4;          // MPa
  double k = 7.2;            // bulk-like penalty, MPa
  double C3 = 2e-5;          // passive fibre stiffness, MPa
  double C4 = 21.0;          // passive fibre exponent
  double sigma_max = 0.3;    // MPa, Cauchy stress at λ_opt
  double lambda_opt = 1.3;
  double dW_asc = 0.15, nu_asc = 2.0;   // ascending limb (λ_s <= λ_opt)
  double dW_dsc = 0.16, nu_dsc = 6.0;   // descending limb
  double gamma = 1.0;        // muscle volume fraction: 1 muscle, 0 tendon
  FibreStressFrame fibre_frame = FibreStressFrame::mesh;

  // Paper Table 2. Tendon and transition zone get the muscle's k/μ ratio (≈ 468): k ≈ 72 MPa.
  static MaterialParameters muscle();
  static MaterialParameters tendon();
  static MaterialParameters transition();   // γ = 0.04, C3/C4 between muscle and tendon (eq. 6)
  // Throws std::invalid_argument naming the field when a parameter is not positive/finite.
  void validate() const;
};

// Per-region loading of the fibre law.
struct FibreLoad {
  double prestretch = 0.0;   // ε_pre, added to λ_C
  double activation = 0.0;   // α in [0, 1]
};

// Voigt order (11, 22, 33, 12, 23, 13); the tangent maps δE_v = (δE11, δE22, δE33, 2δE12,
// 2δE23, 2δE13) to δS_v, i.e. it is ℂ = ∂S/∂E = 2 ∂S/∂C.
using Voigt6 = Eigen::Matrix<double, 6, 1>;
using Tangent6 = Eigen::Matrix<double, 6, 6>;

struct StressTangent {
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Tangent6 tangent = Tangent6::Zero();
};

struct FibreState {
  double lambda_C = 1.0;     // current fibre stretch sqrt(M : C)
  double lambda_s = 1.0;     // stretch seen by the fibre law, λ_C + ε_pre
  double S_passive = 0.0;    // S^ff of the passive term in the mesh frame, MPa
  double S_active = 0.0;     // S^ff of γ α S_act in the mesh frame, MPa
};

// The whole law (isochoric + volumetric + fibre). a0 is a unit vector in the reference frame.
StressTangent stress_tangent(const MaterialParameters& p, const Eigen::Matrix3d& C,
                             const Eigen::Vector3d& a0, const FibreLoad& load);

// Everything but the volumetric term, for formulations that treat the volume separately
// (averaged nodal pressure): S = S_iso + S_pas + γ α S_act.
StressTangent deviatoric_stress_tangent(const MaterialParameters& p, const Eigen::Matrix3d& C,
                                        const Eigen::Vector3d& a0, const FibreLoad& load);
// Its stress alone, bit for bit the same S, for residual evaluations.
Eigen::Matrix3d deviatoric_stress(const MaterialParameters& p, const Eigen::Matrix3d& C,
                                  const Eigen::Vector3d& a0, const FibreLoad& load);

// Volumetric energy U(J) = k/2 (J - 1)^2 and its derivatives dU/dJ, d²U/dJ².
struct Volumetric { double energy, pressure, dpressure_dJ; };
Volumetric volumetric(double k, double J);

FibreState fibre_state(const MaterialParameters& p, const Eigen::Matrix3d& C,
                       const Eigen::Vector3d& a0, const FibreLoad& load);

// S^ff of the whole fibre term in the mesh frame (the coefficient of M in S) at fibre stretch
// λ_C: passive + γ α active, with p.fibre_frame's factor. For 1-D models of the same fibre.
double fibre_stress(const MaterialParameters& p, double lambda_C, const FibreLoad& load);

// Scalar fibre laws S^ff(λ_s) of eqs. 4-5 (the coefficient of M in the law's own frame),
// exposed for 1-D references and tests.
double passive_fibre_stress(const MaterialParameters& p, double lambda_s);
double active_fibre_stress(const MaterialParameters& p, double lambda_s);   // without γ α

}  // namespace prestretch::fe
