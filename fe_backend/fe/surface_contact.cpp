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

namespace {

// Boundary triangles of the tets of `regions`, oriented with the normal pointing away from the
// tet they belong to (outward).
std::vector<std::array<int, 3>> outward_boundary(const Mesh& mesh, const std::vector<int>& regions) {
  static const int local[4][4] = {{1, 2, 3, 0}, {0, 2, 3, 1}, {0, 1, 3, 2}, {0, 1, 2, 3}};
  std::map<std::array<int, 3>, std::pair<int, std::array<int, 4>>> seen;   // sorted face -> count, tet face
  for (int e = 0; e < mesh.num_tets(); ++e) {
    if (std::find(regions.begin(), regions.end(), mesh.tet_region[e]) == regions.end()) continue;
    const auto& t = mesh.tets[e];
    for (const auto& f : local) {
      std::array<int, 3> key{t[f[0]], t[f[1]], t[f[2]]};
      std::sort(key.begin(), key.end());
      auto& entry = seen[key];
      ++entry.first;
      entry.second = {t[f[0]], t[f[1]], t[f[2]], t[f[3]]};
    }
  }
  std::vector<std::array<int, 3>> faces;
  for (const auto& [key, entry] : seen) {
    if (entry.first != 1) continue;
    const auto& [i, j, k, opposite] = entry.second;
    const Eigen::Vector3d n =
        (mesh.nodes.col(j) - mesh.nodes.col(i)).cross(mesh.nodes.col(k) - mesh.nodes.col(i));
    if (n.dot(mesh.nodes.col(opposite) - mesh.nodes.col(i)) > 0.0)
      faces.push_back({i, k, j});
    else
      faces.push_back({i, j, k});
  }
  return faces;
}

}  // namespace

SurfaceContactSearch::SurfaceContactSearch(const Mesh& mesh, const SurfaceContact& contact,
                                           const Eigen::Matrix3Xd& x, const std::vector<char>& skip)
    : contact_(contact) {
  std::vector<int> regions;
  for (const std::string& r : contact.master_regions) regions.push_back(mesh.region(r));
  std::vector<char> master_node(mesh.num_nodes(), 0);
  for (const auto& f : outward_boundary(mesh, regions)) {
    bool skipped = false;
    for (int a : f) skipped = skipped || skip[a];
    if (skipped) continue;
    faces_.push_back(f);
  }
  for (int e = 0; e < mesh.num_tets(); ++e)
    if (std::find(regions.begin(), regions.end(), mesh.tet_region[e]) != regions.end())
      for (int a : mesh.tets[e]) master_node[a] = 1;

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
    if (skip[a] || master_node[a]) continue;   // a body does not contact itself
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
  for (std::size_t s = 0; s < slaves_.size(); ++s) {
    const Eigen::Vector3d y = x.col(slaves_[s]);
    // Among the candidate triangles whose plane projection of y lies inside them, the node is in
    // contact with the nearest one it is behind, unless it is in front of a nearer one. (The
    // distance to the closest boundary point would be 0 for a node that lies in the plane of a
    // side wall, e.g. two blocks flush at their sides, and miss the face it has pressed into.)
    double depth = std::numeric_limits<double>::infinity(), front = depth;
    SurfaceContactTerm term;
    for (int q = candidate_ptr_[s]; q < candidate_ptr_[s + 1]; ++q) {
      const auto& f = faces_[candidates_[q]];
      const Eigen::Vector3d a = x.col(f[0]), b = x.col(f[1]), c = x.col(f[2]);
      const Eigen::Vector3d ab = b - a, ac = c - a, normal_area = ab.cross(ac);
      const double area2 = normal_area.squaredNorm();
      if (!(area2 > 0.0)) continue;
      // Barycentric coordinates of the projection (Cramer's rule in the plane).
      const Eigen::Vector3d ay = y - a;
      const double v = ay.cross(ac).dot(normal_area) / area2, w = ab.cross(ay).dot(normal_area) / area2;
      const double tol = 1e-9;
      if (v < -tol || w < -tol || v + w > 1.0 + tol) continue;
      const Eigen::Vector3d normal = normal_area / std::sqrt(area2);
      const double g = normal.dot(ay);
      const double flush = 1e-9 * std::sqrt(std::sqrt(area2));   // in the face's plane
      if (g > flush) {
        front = std::min(front, g);
      } else if (g < -flush && -g < depth) {
        depth = -g;
        term.face = f;
        const double vc = std::clamp(v, 0.0, 1.0), wc = std::clamp(w, 0.0, 1.0 - vc);
        term.xi = {1.0 - vc - wc, vc, wc};
        term.outward = normal;
      }
    }
    if (!std::isfinite(depth) || front < depth || depth > contact_.max_depth) continue;
    term.node = slaves_[s];
    term.depth = depth;
    term.stiffness = contact_.stiffness;
    out.push_back(term);
  }
}

SurfacePenetration max_surface_penetration(const Problem& problem, const Eigen::Matrix3Xd& x) {
  SurfacePenetration worst;
  if (problem.surface_contacts.empty()) return worst;
  std::vector<char> carried(problem.mesh.num_nodes(), 0);
  if (problem.hinge)
    for (int a : problem.mesh.node_set(problem.hinge->node_set)) carried[a] = 1;
  std::vector<SurfaceContactTerm> terms;
  for (const SurfaceContact& c : problem.surface_contacts) {
    terms.clear();
    SurfaceContactSearch(problem.mesh, c, x, carried).active_terms(x, terms);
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
