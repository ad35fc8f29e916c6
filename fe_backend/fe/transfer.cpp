#include "fe_backend/fe/transfer.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <vector>

namespace prestretch::fe {
namespace {

// Body per tet of a mesh, by its region.
std::vector<int> tet_bodies(const Mesh& mesh, const BodyOfRegion& body_of_region) {
  std::vector<int> of_region(mesh.region_names.size());
  for (std::size_t r = 0; r < of_region.size(); ++r) of_region[r] = body_of_region(mesh.region_names[r]);
  std::vector<int> out(mesh.tets.size());
  for (std::size_t e = 0; e < out.size(); ++e) out[e] = of_region[mesh.tet_region[e]];
  return out;
}

// The map from a point to the barycentric coordinates 1..3 of a tet (the 0th is 1 − their sum).
struct Barycentric {
  Eigen::Matrix3d inverse;
  Eigen::Vector3d origin;
  Eigen::Vector4d at(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d l = inverse * (x - origin);
    return {1.0 - l.sum(), l[0], l[1], l[2]};
  }
};

}  // namespace

Eigen::Matrix3Xd transfer_displacement(const Mesh& from, const Eigen::Matrix3Xd& u_from, const Mesh& to,
                                       const BodyOfRegion& body_of_region) {
  if (u_from.cols() != from.num_nodes())
    throw std::invalid_argument("transfer_displacement: the displacement has " + std::to_string(u_from.cols()) +
                                " nodes, its mesh " + std::to_string(from.num_nodes()));
  const std::vector<int> from_body = tet_bodies(from, body_of_region);
  const std::vector<int> to_body = tet_bodies(to, body_of_region);
  int bodies = 0;
  for (int b : from_body) bodies = std::max(bodies, b + 1);
  for (int b : to_body) bodies = std::max(bodies, b + 1);

  std::vector<std::vector<int>> tets_of_body(bodies);
  std::vector<Barycentric> maps(from.tets.size());
  for (int e = 0; e < from.num_tets(); ++e) {
    if (from_body[e] < 0) continue;
    tets_of_body[from_body[e]].push_back(e);
    const auto& t = from.tets[e];
    Eigen::Matrix3d edges;
    for (int k = 0; k < 3; ++k) edges.col(k) = from.nodes.col(t[k + 1]) - from.nodes.col(t[0]);
    maps[e] = {edges.inverse(), from.nodes.col(t[0])};
  }
  std::vector<int> node_body(to.num_nodes(), -1);
  for (int e = 0; e < to.num_tets(); ++e)
    if (to_body[e] >= 0)
      for (int a : to.tets[e]) node_body[a] = to_body[e];

  Eigen::Matrix3Xd u = Eigen::Matrix3Xd::Zero(3, to.num_nodes());
  for (int a = 0; a < to.num_nodes(); ++a) {
    const int b = node_body[a];
    if (b < 0) continue;
    if (tets_of_body[b].empty())
      throw std::invalid_argument("transfer_displacement: node " + std::to_string(a) +
                                  " belongs to a body the source mesh has no tets of");
    const Eigen::Vector3d x = to.nodes.col(a);
    int best = -1;
    double best_distance = std::numeric_limits<double>::infinity();
    Eigen::Vector4d best_weights;
    for (int e : tets_of_body[b]) {
      const Eigen::Vector4d w = maps[e].at(x);
      if (w.minCoeff() >= 0.0) {   // inside
        best = e;
        best_weights = w;
        break;
      }
      // Outside: the distance to the point of the tet with the negative coordinates clipped (a
      // point on its boundary near x; the smallest coordinate alone is no distance: a thin tet
      // gives large ones for points close by).
      const Eigen::Vector4d clipped = w.cwiseMax(0.0) / w.cwiseMax(0.0).sum();
      const auto& t = from.tets[e];
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int k = 0; k < 4; ++k) p += clipped[k] * from.nodes.col(t[k]);
      const double distance = (x - p).squaredNorm();
      if (distance < best_distance) {
        best_distance = distance;
        best = e;
        best_weights = w;
      }
    }
    const auto& t = from.tets[best];
    for (int k = 0; k < 4; ++k) u.col(a) += best_weights[k] * u_from.col(t[k]);
  }
  return u;
}

}  // namespace prestretch::fe
