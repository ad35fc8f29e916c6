#pragma once
// Frictionless penalty contact of nodes with the boundary of a deformable body (muscle on muscle,
// Problem::surface_contacts), node to surface. A slave node x inside the master body is at depth
// d = |p − x| below the closest point p = Σ ξ_i x_i of the boundary triangles; inside or outside
// is decided by the triangle's outward normal, or where several triangles share p (an edge or a
// vertex) by the sum of their normals. The node carries E(d) with the force f = E'(d) = k d, or
// with smoothing s > 0 the rounded onset f = k d²/(2s) for d < s and k (d − s/2) beyond (as the
// capsule contact, contact.hpp): the contact stiffness then grows from 0 instead of jumping to k,
// so Newton does not cycle with nodes going in and out. With m = (p − x)/d,
//   ∂E/∂x = −f m,   ∂E/∂x_i = f ξ_i m
// exactly. The tangent over X = (x, x_1, x_2, x_3) is f' G Gᵀ + f ∂G/∂X with G = ∂d/∂X =
// (−m, ξ_1 m, ξ_2 m, ξ_3 m) (surface_contact_tangent). Its ∂G/∂X holds the turning of the
// triangle with its nodes and the sliding of p: of order f/L, L the edge length, which a soft
// master body cannot do without (a weak muscle pressed by a taut one carries tens of N of contact
// force on tets whose own stiffness is a fraction of 1 N/mm). It is symmetric and may be
// indefinite. The slave-node approximation the tangent used before, blocks
// c_a c_b [f' m mᵀ + (f/d)(P − m mᵀ)] with c = (1, −ξ_1, −ξ_2, −ξ_3) and P the Hessian of ½ d² in
// x (m mᵀ inside a triangle, I − e eᵀ on an edge of direction e, I at a vertex), exact in the
// slave node only and positive semi-definite, stays available (SurfaceContact::exact_tangent).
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
  std::array<double, 3> xi{};        // barycentric coordinates of the closest point p
  double depth = 0.0;                // mm, > 0
  Eigen::Vector3d outward = Eigen::Vector3d::Zero();   // m = (p − x)/d, unit
  // Where p lies: 3 inside the triangle or straight behind its plane, 2 on the edge
  // (face[edge[0]], face[edge[1]]), 1 at the vertex face[edge[0]].
  int feature = 3;
  std::array<int, 2> edge{0, 1};
  Eigen::Matrix3d projector = Eigen::Matrix3d::Zero(); // P, the Hessian of ½ d² in x
  double force = 0.0;                // f(d), N
  double force_rate = 0.0;           // f'(d), N/mm
  bool exact_tangent = true;         // SurfaceContact::exact_tangent of its contact
};

// The tangent of one term over (x, x_1, x_2, x_3), the slave node and the triangle's nodes at
// positions x: f' G Gᵀ + f ∂G/∂X (above). G is exact wherever the closest point is unique (the
// closest point's envelope: p moves on the triangle, so ∂d/∂ξ = 0); ∂G/∂X is taken by central
// differences of G with a step of at most 1e-6 mm and 1 % of d, since the closed form of the
// second derivatives of a unit normal would be long and the terms are few (tens per assembly).
Eigen::Matrix<double, 12, 12> surface_contact_tangent(const SurfaceContactTerm& term, const Eigen::Matrix3Xd& x);

// The master body of a contact as the search needs it from the mesh's topology: its outward
// boundary triangles without a skipped node, and which nodes belong to it (a body does not
// contact itself).
struct MasterSurface {
  std::vector<std::array<int, 3>> faces;
  std::vector<char> nodes;   // per mesh node
};
MasterSurface master_surface(const Mesh& mesh, const SurfaceContact& contact,
                             const std::vector<char>& skip);

class SurfaceContactSearch {
 public:
  // Outward boundary triangles of the tets of contact.master_regions and the candidate pairs at
  // positions x. Slave nodes with skip[node] != 0, and triangles with a skipped node, are left
  // out (the assembler skips nodes carried by the hinge).
  SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact, const Eigen::Matrix3Xd& x,
                       const std::vector<char>& skip);
  // The same with the master body given (master_surface(mesh, contact, skip)).
  SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact, const MasterSurface& master,
                       const Eigen::Matrix3Xd& x, const std::vector<char>& skip);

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

// What the penetration check needs of the mesh's topology, found once per problem: the nodes
// carried by the hinge (they take no part) and the master body of each surface contact.
struct SurfaceContactMasters {
  std::vector<char> carried;
  std::vector<MasterSurface> masters;   // per Problem::surface_contacts
};
SurfaceContactMasters surface_contact_masters(const Problem& problem);

// Deepest surface-contact penetration at positions x (candidates searched at x, within each
// contact's max_depth: the same terms as its wider search_radius gives), the contact's name and
// the nodes in contact.
struct SurfacePenetration {
  double depth = 0.0;   // mm
  std::string contact;
  int nodes_in_contact = 0;
};
SurfacePenetration max_surface_penetration(const Problem& problem,
                                           const SurfaceContactMasters& masters,
                                           const Eigen::Matrix3Xd& x);

// Closest point of the triangle (a, b, c) to y, with its barycentric coordinates; *interior is
// true when it lies inside the triangle (not on an edge or vertex).
Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c, const Eigen::Vector3d& y,
                                          std::array<double, 3>& xi, bool* interior = nullptr);

}  // namespace prestretch::fe
