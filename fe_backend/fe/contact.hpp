#pragma once
// Interactions of single nodes with rigid bodies: frictionless penalty contact with capsules and
// linear springs to anchor points (Problem::contacts, Problem::springs). Each term is an energy
// E(x, θ) of one node position x and, for a body carried by the hinge, the hinge angle θ.
//
// A carried body is handled in its own (reference) frame: y = c + R(θ)ᵀ (x − c), E = φ(y), so
//   ∂E/∂x = R g,            ∂E/∂θ = g · t,                 t = dy/dθ = −n × (y − c)
//   ∂²E/∂x² = R H Rᵀ,       ∂²E/∂x∂θ = n × (R g) + R H t,  ∂²E/∂θ² = tᵀ H t + g · (n × (n × (y − c)))
// with g = ∇φ(y), H = ∇²φ(y). For a fixed body y = x and the θ terms vanish.
//
// Capsule: φ = ½ k (r − d)² for d < r, d = |y − p(y)| the distance to the segment (p the closest
// point), ∇φ = −k (r − d) u, ∇²φ = k u uᵀ − k (r − d) ∇²d, ∇²d = (I − u uᵀ − s sᵀ)/d on the
// cylinder (s the axis), (I − u uᵀ)/d on the spherical caps.
// Spring: φ = ½ k (ℓ − ℓ0)², ∇φ = k (ℓ − ℓ0) u, ∇²φ = k u uᵀ + k (ℓ − ℓ0)/ℓ (I − u uᵀ).
//
// The penalty leaves a penetration δ = f/k under a node force f: choose k from the largest
// expected contact force per node and the tolerated depth (the arm: docs/arm.md).
#include <Eigen/Dense>
#include <string>
#include <vector>

#include "fe_backend/fe/problem.hpp"

namespace prestretch::fe {

struct NodeInteraction {
  int node = -1;
  double energy = 0.0;                                   // N·mm
  Eigen::Vector3d dx = Eigen::Vector3d::Zero();          // ∂E/∂x, N
  double dtheta = 0.0;                                   // ∂E/∂θ, N·mm
  Eigen::Matrix3d dxdx = Eigen::Matrix3d::Zero();        // N/mm
  Eigen::Vector3d dxdtheta = Eigen::Vector3d::Zero();    // N
  double dthetadtheta = 0.0;                             // N·mm
};

// The active contact and spring terms at node positions x and hinge angle θ (0 and bodies fixed
// when the problem has no hinge). Nodes with skip[node] != 0 are left out (the assembler skips
// nodes carried by the hinge). Hessian members are filled only when `hessian`.
void node_interactions(const Problem& problem, const Eigen::Matrix3Xd& x, double theta,
                       bool hessian, const std::vector<char>& skip,
                       std::vector<NodeInteraction>& out);

// Nodes whose interaction energy can depend on θ (candidates of carried capsules, springs to
// carried anchors): their free equations couple to θ in the tangent's sparsity pattern.
std::vector<int> hinge_coupled_nodes(const Problem& problem);

// Deepest penetration of a candidate node into its capsule at positions x and angle θ.
struct Penetration {
  double depth = 0.0;     // mm, 0 when no node is inside a capsule
  int node = -1;
  std::string capsule;
  int nodes_in_contact = 0;
};
Penetration max_penetration(const Problem& problem, const Eigen::Matrix3Xd& x, double theta);

// Moves each candidate node that lies deeper than `keep_depth` (mm) inside its capsule at angle θ
// along the capsule's normal to that depth, in place (nodes carried by the hinge or with a
// prescribed component are left where they are): a start for Newton without the penalty forces of
// a deep penetration, as where a displacement transferred from a coarser mesh (fe/transfer.hpp)
// puts a rounder surface through a bone, while the shallow penetrations of a penalty equilibrium
// stay. A node moves only as far as each tet around it keeps a fifth of its reference volume
// (the move halved up to four times, else not made). Returns the number of nodes moved.
int push_out_of_capsules(const Problem& problem, Eigen::Matrix3Xd& x, double theta, double keep_depth = 0.0);

// Closest point of the segment a-b to y (a == b gives a sphere).
Eigen::Vector3d closest_point_on_segment(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                         const Eigen::Vector3d& y, bool* interior = nullptr);

}  // namespace prestretch::fe
