#pragma once
// Closed-form-style references for homogeneous deformations of the muscle-tendon law: with the
// fibre along a coordinate axis, a homogeneous state has a diagonal F = diag(λ1, λ2, λ3), and
// the free stretches follow from S_ii = 0 on the traction-free axes, a system of at most three
// scalar equations solved by Newton to machine precision (dS_ii/dλ_j = ℂ_iijj λ_j). These are the
// 1-D solutions that the FE solver must reproduce on a box (issue 3, verification 2).
#include <array>

#include "fe_backend/fe/material.hpp"

namespace prestretch::fe {

struct PrincipalState {
  Eigen::Vector3d stretch = Eigen::Vector3d::Ones();   // λ1, λ2, λ3
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();         // second Piola-Kirchhoff stress, MPa
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero();         // first Piola-Kirchhoff (nominal) stress F S
  int newton_iterations = 0;
  double residual = 0.0;                               // max |S_ii| over the free axes, MPa
  // Cauchy stress σ_ii = λ_i² S_ii / J.
  Eigen::Vector3d cauchy() const;
};

// Homogeneous state with the fibre along coordinate axis `fibre_axis` (0, 1, 2). Axes with
// free[i] are traction free (S_ii = 0, their stretch is solved for from `start`); the others
// keep start[i]. Throws std::runtime_error if Newton does not converge to |S_ii| <= 1e-14 MPa
// relative to the stress scale.
PrincipalState principal_equilibrium(const MaterialParameters& p, int fibre_axis,
                                     const FibreLoad& load, const Eigen::Vector3d& start,
                                     const std::array<bool, 3>& free);

// Uniaxial stretch λ along the fibre (axis 2), lateral axes free.
PrincipalState uniaxial_along_fibre(const MaterialParameters& p, const FibreLoad& load, double lambda);
// Uniaxial stretch λ along axis 0, fibre along axis 2; axes 1 and 2 free (λ2 ≠ λ3).
PrincipalState uniaxial_across_fibre(const MaterialParameters& p, const FibreLoad& load, double lambda);
// A traction-free block, fibre along axis 2 (contracts under activation / pre-stretch).
PrincipalState free_contraction(const MaterialParameters& p, const FibreLoad& load);

}  // namespace prestretch::fe
