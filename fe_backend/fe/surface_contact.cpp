#include "fe_backend/fe/surface_contact.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>

namespace prestretch::fe {

Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c, const Eigen::Vector3d& y,
                                          std::array<double, 3>& xi, bool* interior) {
  // Voronoi regions of the vertices, then the edges, then the face (Ericson 2005, §5.1.5).
  if (interior) *interior = false;
  const Eigen::Vector3d ab = b - a, ac = c - a, ay = y - a;
  const double d1 = ab.dot(ay), d2 = ac.dot(ay);
  if (d1 <= 0.0 && d2 <= 0.0) {
    xi = {1.0, 0.0, 0.0};
    return a;
  }
  const Eigen::Vector3d by = y - b;
  const double d3 = ab.dot(by), d4 = ac.dot(by);
  if (d3 >= 0.0 && d4 <= d3) {
    xi = {0.0, 1.0, 0.0};
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    xi = {1.0 - v, v, 0.0};
    return a + v * ab;
  }
  const Eigen::Vector3d cy = y - c;
  const double d5 = ab.dot(cy), d6 = ac.dot(cy);
  if (d6 >= 0.0 && d5 <= d6) {
    xi = {0.0, 0.0, 1.0};
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    xi = {1.0 - w, 0.0, w};
    return a + w * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    xi = {0.0, 1.0 - w, w};
    return b + w * (c - b);
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  xi = {1.0 - v - w, v, w};
  if (interior) *interior = true;
  return a + v * ab + w * ac;
}

MasterSurface master_surface(const Mesh& mesh, const SurfaceContact& contact,
                             const std::vector<char>& skip) {
  std::vector<char> master_region(mesh.region_names.size(), 0);
  for (const std::string& r : contact.master_regions) master_region[mesh.region(r)] = 1;
  MasterSurface out;
  out.nodes.assign(mesh.num_nodes(), 0);
  std::vector<std::array<int, 4>> tets;
  for (int e = 0; e < mesh.num_tets(); ++e)
    if (master_region[mesh.tet_region[e]]) {
      tets.push_back(mesh.tets[e]);
      for (int a : mesh.tets[e]) out.nodes[a] = 1;
    }
  for (const auto& f : boundary_faces(mesh.nodes, tets))
    if (!skip[f[0]] && !skip[f[1]] && !skip[f[2]]) out.faces.push_back(f);
  return out;
}

SurfaceContactSearch::SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact,
                                           const Eigen::Matrix3Xd& x, const std::vector<char>& skip)
    : SurfaceContactSearch(mesh, contact, master_surface(mesh, contact, skip), x, skip) {}

SurfaceContactSearch::SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact,
                                           const MasterSurface& master, const Eigen::Matrix3Xd& x,
                                           const std::vector<char>& skip)
    : contact_(contact), faces_(master.faces) {
  // Uniform grid of cell size h over the faces' bounding boxes grown by the search radius.
  const double R = contact.search_radius;
  double h = R;
  for (const auto& f : faces_)
    for (int q = 0; q < 3; ++q) h = std::max(h, (x.col(f[q]) - x.col(f[(q + 1) % 3])).norm());
  auto cell = [h](const Eigen::Vector3d& p) {
    return std::array<long, 3>{static_cast<long>(std::floor(p.x() / h)),
                               static_cast<long>(std::floor(p.y() / h)),
                               static_cast<long>(std::floor(p.z() / h))};
  };
  auto key = [](const std::array<long, 3>& c) {
    return (c[0] * 73856093L) ^ (c[1] * 19349663L) ^ (c[2] * 83492791L);
  };
  std::unordered_multimap<long, int> grid;
  for (std::size_t f = 0; f < faces_.size(); ++f) {
    Eigen::Vector3d lo = x.col(faces_[f][0]), hi = lo;
    for (int a : faces_[f]) {
      lo = lo.cwiseMin(x.col(a));
      hi = hi.cwiseMax(x.col(a));
    }
    const auto c0 = cell(lo.array() - R), c1 = cell(hi.array() + R);
    for (long i = c0[0]; i <= c1[0]; ++i)
      for (long j = c0[1]; j <= c1[1]; ++j)
        for (long k = c0[2]; k <= c1[2]; ++k) grid.emplace(key({i, j, k}), static_cast<int>(f));
  }

  const std::vector<int>& nodes = mesh.node_set(contact.node_set);
  candidate_ptr_.push_back(0);
  std::vector<int> found;
  for (int a : nodes) {
    if (skip[a] || master.nodes[a]) continue;   // a body does not contact itself
    const Eigen::Vector3d y = x.col(a);
    found.clear();
    const auto range = grid.equal_range(key(cell(y)));
    for (auto it = range.first; it != range.second; ++it) {
      const auto& f = faces_[it->second];
      std::array<double, 3> xi;
      const Eigen::Vector3d p = closest_point_on_triangle(x.col(f[0]), x.col(f[1]), x.col(f[2]), y, xi);
      if ((p - y).norm() <= R) found.push_back(it->second);
    }
    if (found.empty()) continue;
    std::sort(found.begin(), found.end());
    found.erase(std::unique(found.begin(), found.end()), found.end());
    slaves_.push_back(a);
    candidates_.insert(candidates_.end(), found.begin(), found.end());
    candidate_ptr_.push_back(static_cast<int>(candidates_.size()));
  }
}

void SurfaceContactSearch::active_terms(const Eigen::Matrix3Xd& x,
                                        std::vector<SurfaceContactTerm>& out) const {
  struct Candidate {
    double distance;
    Eigen::Vector3d closest, normal;
    std::array<double, 3> xi;
    int face;
  };
  std::vector<Candidate> near;
  for (std::size_t s = 0; s < slaves_.size(); ++s) {
    const Eigen::Vector3d y = x.col(slaves_[s]);
    near.clear();
    for (int q = candidate_ptr_[s]; q < candidate_ptr_[s + 1]; ++q) {
      const auto& f = faces_[candidates_[q]];
      const Eigen::Vector3d a = x.col(f[0]), b = x.col(f[1]), c = x.col(f[2]);
      const Eigen::Vector3d normal_area = (b - a).cross(c - a);
      if (!(normal_area.squaredNorm() > 0.0)) continue;
      Candidate k;
      k.closest = closest_point_on_triangle(a, b, c, y, k.xi);
      k.distance = (k.closest - y).norm();
      k.normal = normal_area.normalized();
      k.face = candidates_[q];
      near.push_back(k);
    }
    if (near.empty()) continue;
    // The closest point (strictly the smallest distance, so that a triangle containing the
    // projection wins over its neighbour's edge point); where several triangles share it (an
    // edge or a vertex), the sum of their normals decides inside or outside (a pseudo-normal).
    const Candidate& best = *std::min_element(
        near.begin(), near.end(), [](const Candidate& u, const Candidate& v) { return u.distance < v.distance; });
    const double d = best.distance;
    if (!(d > 0.0) || d > contact_.max_depth) continue;
    Eigen::Vector3d normals = Eigen::Vector3d::Zero();
    for (const Candidate& k : near)
      if ((k.closest - best.closest).norm() <= 1e-9 * (1.0 + d)) normals += k.normal;
    if (normals.dot(y - best.closest) >= 0.0) continue;   // outside
    SurfaceContactTerm term;
    term.node = slaves_[s];
    term.face = faces_[best.face];
    term.xi = best.xi;
    term.depth = d;
    term.outward = (best.closest - y) / d;
    const double k = contact_.stiffness, sm = contact_.smoothing;
    if (sm > 0.0 && d < sm) {
      term.force = k * d * d / (2.0 * sm);
      term.force_rate = k * d / sm;
    } else {
      term.force = k * (d - (sm > 0.0 ? 0.5 * sm : 0.0));
      term.force_rate = k;
    }
    term.exact_tangent = contact_.exact_tangent;
    // Hessian of ½ d² in y: the normal direction when y is straight behind the plane of the
    // triangle (inside it, or on an edge or vertex between coplanar triangles), the plane normal
    // to the edge on an edge, every direction at a vertex.
    const int on = (best.xi[0] > 0.0) + (best.xi[1] > 0.0) + (best.xi[2] > 0.0);
    if (on == 3 || std::abs(best.normal.dot(term.outward)) > 1.0 - 1e-9) {
      term.feature = 3;
      term.projector = best.normal * best.normal.transpose();
    } else if (on == 2) {
      term.feature = 2;
      term.edge = {best.xi[0] > 0.0 ? 0 : 1, best.xi[2] > 0.0 ? 2 : 1};
      const Eigen::Vector3d e = (x.col(term.face[term.edge[1]]) - x.col(term.face[term.edge[0]])).normalized();
      term.projector = Eigen::Matrix3d::Identity() - e * e.transpose();
    } else {
      term.feature = 1;
      term.edge[0] = best.xi[0] > 0.0 ? 0 : best.xi[1] > 0.0 ? 1 : 2;
      term.projector = Eigen::Matrix3d::Identity();
    }
    out.push_back(term);
  }
}

namespace {
// G = ∂d/∂(x, x_1, x_2, x_3) for the slave x and the triangle nodes in the columns of X, with the
// closest point on the term's feature (the triangle's plane, an edge's line or a vertex), so that
// G is smooth in X: differences across the border of a triangle see the neighbour's part of a
// flat surface, not this triangle's edge.
Eigen::Matrix<double, 12, 1> depth_gradient(const Eigen::Matrix<double, 3, 4>& X, const SurfaceContactTerm& t) {
  const Eigen::Vector3d y = X.col(0);
  std::array<double, 3> xi{0.0, 0.0, 0.0};
  Eigen::Vector3d p;
  if (t.feature == 3) {
    const Eigen::Vector3d a = X.col(1), e1 = X.col(2) - a, e2 = X.col(3) - a;
    Eigen::Matrix2d A;
    A << e1.dot(e1), e1.dot(e2), e1.dot(e2), e2.dot(e2);
    const Eigen::Vector2d vw = A.inverse() * Eigen::Vector2d(e1.dot(y - a), e2.dot(y - a));
    xi = {1.0 - vw[0] - vw[1], vw[0], vw[1]};
    p = a + vw[0] * e1 + vw[1] * e2;
  } else if (t.feature == 2) {
    const int i = t.edge[0], j = t.edge[1];
    const Eigen::Vector3d a = X.col(1 + i), e = X.col(1 + j) - a;
    const double along = e.dot(y - a) / e.squaredNorm();
    xi[i] = 1.0 - along;
    xi[j] = along;
    p = a + along * e;
  } else {
    xi[t.edge[0]] = 1.0;
    p = X.col(1 + t.edge[0]);
  }
  const Eigen::Vector3d m = (p - y).normalized();
  Eigen::Matrix<double, 12, 1> g;
  g << -m, xi[0] * m, xi[1] * m, xi[2] * m;
  return g;
}
}  // namespace

Eigen::Matrix<double, 12, 12> surface_contact_tangent(const SurfaceContactTerm& term, const Eigen::Matrix3Xd& x) {
  Eigen::Matrix<double, 3, 4> X;
  X << x.col(term.node), x.col(term.face[0]), x.col(term.face[1]), x.col(term.face[2]);
  const Eigen::Matrix<double, 12, 1> g = depth_gradient(X, term);
  const double h = std::min(1e-6, 0.01 * term.depth);
  Eigen::Matrix<double, 12, 12> dG;
  for (int j = 0; j < 12; ++j) {
    Eigen::Matrix<double, 3, 4> plus = X, minus = X;
    plus(j % 3, j / 3) += h;
    minus(j % 3, j / 3) -= h;
    dG.col(j) = (depth_gradient(plus, term) - depth_gradient(minus, term)) / (2.0 * h);
  }
  return term.force_rate * g * g.transpose() + term.force * 0.5 * (dG + dG.transpose());
}

SurfaceContactMasters surface_contact_masters(const Problem& problem) {
  SurfaceContactMasters out;
  out.carried.assign(problem.mesh.num_nodes(), 0);
  if (problem.hinge)
    for (int a : problem.mesh.node_set(problem.hinge->node_set)) out.carried[a] = 1;
  // A body is the master of several contacts (one per other body that may touch it).
  std::map<std::vector<std::string>, std::size_t> first;
  for (const SurfaceContact& c : problem.surface_contacts) {
    const auto [it, added] = first.emplace(c.master_regions, out.masters.size());
    out.masters.push_back(added ? master_surface(problem.mesh, c, out.carried) : out.masters[it->second]);
  }
  return out;
}

SurfacePenetration max_surface_penetration(const Problem& problem,
                                           const SurfaceContactMasters& masters,
                                           const Eigen::Matrix3Xd& x) {
  SurfacePenetration worst;
  std::vector<SurfaceContactTerm> terms;
  for (std::size_t k = 0; k < problem.surface_contacts.size(); ++k) {
    const SurfaceContact& c = problem.surface_contacts[k];
    // Candidates within max_depth rather than the search radius: a node counts only where its
    // closest face lies within max_depth, and every face at that distance is then a candidate,
    // so the terms are the same as with the wider search (the arm's 20 mm search made this
    // report, called after every increment, 4 % of a design point's time).
    SurfaceContact near = c;
    near.search_radius = std::min(c.search_radius, c.max_depth);
    terms.clear();
    SurfaceContactSearch(problem.mesh, near, masters.masters.at(k), x, masters.carried).active_terms(x, terms);
    worst.nodes_in_contact += static_cast<int>(terms.size());
    for (const SurfaceContactTerm& t : terms)
      if (t.depth > worst.depth) {
        worst.depth = t.depth;
        worst.contact = c.name;
      }
  }
  return worst;
}

}  // namespace prestretch::fe
