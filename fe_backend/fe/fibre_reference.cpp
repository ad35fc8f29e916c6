#include "fe_backend/fe/fibre_reference.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace prestretch::fe {

Eigen::Vector3d PrincipalState::cauchy() const {
  const double J = stretch.prod();
  return Eigen::Vector3d(stretch[0] * stretch[0] * S(0, 0), stretch[1] * stretch[1] * S(1, 1),
                         stretch[2] * stretch[2] * S(2, 2)) / J;
}

PrincipalState principal_equilibrium(const MaterialParameters& p, int fibre_axis, const FibreLoad& load,
                                     const Eigen::Vector3d& start, const std::array<bool, 3>& free) {
  if (fibre_axis < 0 || fibre_axis > 2) throw std::invalid_argument("fibre_axis must be 0, 1 or 2");
  const Eigen::Vector3d a0 = Eigen::Vector3d::Unit(fibre_axis);
  PrincipalState st;
  st.stretch = start;
  const double scale = p.k + 2.0 * (p.C1 + p.C2) + p.C3 + p.sigma_max;   // stress scale, MPa
  for (int it = 0; it <= 100; ++it) {
    const Eigen::Matrix3d C = st.stretch.cwiseProduct(st.stretch).asDiagonal();
    const StressTangent s = stress_tangent(p, C, a0, load);
    st.S = s.S;
    st.P = st.stretch.asDiagonal() * s.S;
    st.newton_iterations = it;
    // Residuals and Jacobian on the free axes: δS_ii = Σ_j ℂ_iijj δE_jj, δE_jj = λ_j δλ_j.
    Eigen::Matrix3d Jac = Eigen::Matrix3d::Identity();
    Eigen::Vector3d r = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) {
      if (!free[i]) continue;
      r[i] = s.S(i, i);
      for (int j = 0; j < 3; ++j) Jac(i, j) = free[j] ? s.tangent(i, j) * st.stretch[j] : (i == j ? 1.0 : 0.0);
    }
    st.residual = r.cwiseAbs().maxCoeff();
    if (st.residual <= 1e-14 * scale) return st;
    Eigen::Vector3d d = -Jac.fullPivLu().solve(r);
    // Keep stretches positive (halve a step that would invert).
    double t = 1.0;
    while ((st.stretch + t * d).minCoeff() <= 0.2 * st.stretch.minCoeff()) t *= 0.5;
    st.stretch += t * d;
  }
  throw std::runtime_error("principal_equilibrium: Newton did not converge (residual " +
                           std::to_string(st.residual) + " MPa)");
}

PrincipalState uniaxial_along_fibre(const MaterialParameters& p, const FibreLoad& load, double lambda) {
  const double lt = 1.0 / std::sqrt(lambda);   // incompressible guess
  return principal_equilibrium(p, 2, load, Eigen::Vector3d(lt, lt, lambda), {true, true, false});
}

PrincipalState uniaxial_across_fibre(const MaterialParameters& p, const FibreLoad& load, double lambda) {
  const double lt = 1.0 / std::sqrt(lambda);
  return principal_equilibrium(p, 2, load, Eigen::Vector3d(lambda, lt, lt), {false, true, true});
}

PrincipalState free_contraction(const MaterialParameters& p, const FibreLoad& load) {
  return principal_equilibrium(p, 2, load, Eigen::Vector3d::Ones(), {true, true, true});
}

}  // namespace prestretch::fe
