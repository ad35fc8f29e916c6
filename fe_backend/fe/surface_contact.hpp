#pragma once
// Frictionless penalty contact of nodes with the boundary of a deformable body (muscle on muscle,
// Problem::surface_contacts), node to surface. A slave node x has entered the master body when
// its projection p = Σ ξ_i x_i onto the plane of a boundary triangle (x_1, x_2, x_3) lies inside
// the triangle and x is behind it, at depth d = −m·(x − x_1) with m the outward unit normal; the
// nearest such triangle counts, unless x is in front of a nearer one. The node carries the energy
// E = ½ k d², and
//   ∂d/∂x = −m,   ∂d/∂x_i = ξ_i m
// exactly (the variations of ξ and of m are orthogonal to m at the projection), so the residual
// is the gradient of E. The tangent keeps k (∂d)(∂d)ᵀ and drops k d ∂²d (a Gauss–Newton tangent: exact
// when d → 0, symmetric, positive semi-definite), so Newton converges linearly while the depth
// changes and quadratically once the contact set and depths settle.
//
// Candidate (node, triangle) pairs are found once, at the positions a solve starts from, within
// `search_radius`: they fix the sparsity pattern for that solve. Sliding farther than the radius
// within one solve is not seen.
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

#include "fe_backend/fe/problem.hpp"

namespace prestretch::fe {

struct SurfaceContactTerm {
  int node = -1;
  std::array<int, 3> face{};         // master triangle, outward orientation
  std::array<double, 3> xi{};        // barycentric coordinates of the projection
  double depth = 0.0;                // mm, > 0
  Eigen::Vector3d outward = Eigen::Vector3d::Zero();   // m, the triangle's outward unit normal
  double stiffness = 0.0;            // k, N/mm
};

class SurfaceContactSearch {
 public:
  // Outward boundary triangles of the tets of contact.master_regions and the candidate pairs at
  // positions x. Slave nodes with skip[node] != 0, and triangles with a skipped node, are left
  // out (the assembler skips nodes carried by the hinge).
  SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact, const Eigen::Matrix3Xd& x,
                       const std::vector<char>& skip);

  const std::vector<std::array<int, 3>>& faces() const { return faces_; }
  const std::vector<int>& slaves() const { return slaves_; }
  // Candidate faces of slaves()[s]: candidates_[candidate_ptr_[s] ... candidate_ptr_[s + 1]).
  const std::vector<int>& candidate_ptr() const { return candidate_ptr_; }
  const std::vector<int>& candidates() const { return candidates_; }

  // The terms of the slave nodes inside the master body at positions x, appended to out.
  void active_terms(const Eigen::Matrix3Xd& x, std::vector<SurfaceContactTerm>& out) const;

 private:
  SurfaceContact contact_;
  std::vector<std::array<int, 3>> faces_;
  std::vector<int> slaves_, candidate_ptr_, candidates_;
};

// Deepest surface-contact penetration at positions x (candidates searched at x; nodes carried by
// the problem's hinge take no part), the contact's name and the nodes in contact.
struct SurfacePenetration {
  double depth = 0.0;   // mm
  std::string contact;
  int nodes_in_contact = 0;
};
SurfacePenetration max_surface_penetration(const Problem& problem, const Eigen::Matrix3Xd& x);

// Closest point of the triangle (a, b, c) to y, with its barycentric coordinates; *interior is
// true when it lies inside the triangle (not on an edge or vertex). The candidate search uses it.
Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c, const Eigen::Vector3d& y,
                                          std::array<double, 3>& xi, bool* interior = nullptr);

}  // namespace prestretch::fe
