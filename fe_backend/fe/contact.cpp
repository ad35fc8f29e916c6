#include "fe_backend/fe/contact.hpp"

#include <algorithm>
#include <cmath>

#include "fe_backend/fe/assembly.hpp"   // rotation()

namespace prestretch::fe {

namespace {

// φ(y), ∇φ, ∇²φ of one term in the body frame.
struct BodyTerm {
  bool active = false;
  double energy = 0.0;
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
};

BodyTerm capsule_term(const ContactCapsule& c, const Eigen::Vector3d& y, bool hessian) {
  BodyTerm t;
  bool interior = false;
  const Eigen::Vector3d p = closest_point_on_segment(c.a, c.b, y, &interior);
  const Eigen::Vector3d v = y - p;
  const double d = v.norm();
  if (d >= c.radius || d < 1e-12 * c.radius || c.stiffness == 0.0) return t;   // on the axis: no normal
  const Eigen::Vector3d u = v / d;
  const double gap = c.radius - d, k = c.stiffness, s = c.smoothing;
  // Contact force f(gap) and stiffness f'(gap); energy E = ∫ f.
  double f, df;
  if (s > 0.0 && gap < s) {
    f = k * gap * gap / (2 * s);
    df = k * gap / s;
    t.energy = k * gap * gap * gap / (6 * s);
  } else {
    const double shift = s > 0.0 ? 0.5 * s : 0.0;
    f = k * (gap - shift);
    df = k;
    t.energy = k * s * s / 6.0 + 0.5 * k * ((gap - shift) * (gap - shift) - shift * shift);
  }
  t.active = true;
  t.g = -f * u;
  if (hessian) {
    Eigen::Matrix3d hd = Eigen::Matrix3d::Identity() - u * u.transpose();
    if (interior) {
      const Eigen::Vector3d axis = (c.b - c.a).normalized();
      hd -= axis * axis.transpose();
    }
    t.H = df * u * u.transpose() - f * hd / d;
  }
  return t;
}

BodyTerm spring_term(const AnchorSpring& s, double rest, const Eigen::Vector3d& y, bool hessian) {
  BodyTerm t;
  const Eigen::Vector3d v = y - s.anchor;
  const double l = v.norm();
  t.active = true;
  if (l < 1e-12) {   // zero-length spring at its anchor: φ = ½ k |v|² locally when rest = 0
    t.energy = 0.5 * s.stiffness * rest * rest;
    t.g = s.stiffness * v;
    if (hessian) t.H = s.stiffness * Eigen::Matrix3d::Identity();
    return t;
  }
  const Eigen::Vector3d u = v / l;
  t.energy = 0.5 * s.stiffness * (l - rest) * (l - rest);
  t.g = s.stiffness * (l - rest) * u;
  if (hessian)
    t.H = s.stiffness * u * u.transpose() +
          s.stiffness * (l - rest) / l * (Eigen::Matrix3d::Identity() - u * u.transpose());
  return t;
}

// Maps a body-frame term to (x, θ) derivatives (header comment).
NodeInteraction to_node(int node, const BodyTerm& t, bool carried, const Eigen::Matrix3d& R,
                        const Eigen::Vector3d& n, const Eigen::Vector3d& c,
                        const Eigen::Vector3d& y, bool hessian) {
  NodeInteraction out;
  out.node = node;
  out.energy = t.energy;
  if (!carried) {
    out.dx = t.g;
    if (hessian) out.dxdx = t.H;
    return out;
  }
  const Eigen::Vector3d tt = -n.cross(y - c);
  out.dx = R * t.g;
  out.dtheta = t.g.dot(tt);
  if (hessian) {
    out.dxdx = R * t.H * R.transpose();
    out.dxdtheta = n.cross(R * t.g) + R * (t.H * tt);
    out.dthetadtheta = tt.dot(t.H * tt) + t.g.dot(n.cross(n.cross(y - c)));
  }
  return out;
}

}  // namespace

Eigen::Vector3d closest_point_on_segment(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                         const Eigen::Vector3d& y, bool* interior) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  double s = len2 > 0.0 ? (y - a).dot(ab) / len2 : 0.0;
  const bool inside = s > 0.0 && s < 1.0 && len2 > 0.0;
  s = std::clamp(s, 0.0, 1.0);
  if (interior) *interior = inside;
  return a + s * ab;
}

void node_interactions(const Problem& problem, const Eigen::Matrix3Xd& x, double theta,
                       bool hessian, const std::vector<char>& skip,
                       std::vector<NodeInteraction>& out) {
  out.clear();
  const bool hinge = problem.hinge.has_value();
  const Eigen::Vector3d n =
      hinge ? Eigen::Vector3d(problem.hinge->axis_direction.normalized()) : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d c = hinge ? problem.hinge->axis_point : Eigen::Vector3d::Zero();
  const Eigen::Matrix3d R = hinge ? rotation(n, theta) : Eigen::Matrix3d::Identity();
  auto skipped = [&](int a) { return a < static_cast<int>(skip.size()) && skip[a]; };
  for (const ContactCapsule& cap : problem.contacts) {
    const bool carried = hinge && cap.moves_with_hinge;
    for (int a : problem.mesh.node_set(cap.node_set)) {
      if (skipped(a)) continue;
      const Eigen::Vector3d y = carried ? Eigen::Vector3d(c + R.transpose() * (x.col(a) - c))
                                        : Eigen::Vector3d(x.col(a));
      const BodyTerm t = capsule_term(cap, y, hessian);
      if (t.active) out.push_back(to_node(a, t, carried, R, n, c, y, hessian));
    }
  }
  for (const AnchorSpring& s : problem.springs) {
    if (skipped(s.node) || s.stiffness == 0.0) continue;
    const bool carried = hinge && s.anchor_moves_with_hinge;
    const double rest =
        s.rest_length >= 0.0 ? s.rest_length : (problem.mesh.nodes.col(s.node) - s.anchor).norm();
    const Eigen::Vector3d y = carried ? Eigen::Vector3d(c + R.transpose() * (x.col(s.node) - c))
                                      : Eigen::Vector3d(x.col(s.node));
    out.push_back(to_node(s.node, spring_term(s, rest, y, hessian), carried, R, n, c, y, hessian));
  }
}

std::vector<int> hinge_coupled_nodes(const Problem& problem) {
  std::vector<int> nodes;
  if (!problem.hinge) return nodes;
  for (const ContactCapsule& cap : problem.contacts)
    if (cap.moves_with_hinge) {
      const auto& set = problem.mesh.node_set(cap.node_set);
      nodes.insert(nodes.end(), set.begin(), set.end());
    }
  for (const AnchorSpring& s : problem.springs)
    if (s.anchor_moves_with_hinge) nodes.push_back(s.node);
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  return nodes;
}

Penetration max_penetration(const Problem& problem, const Eigen::Matrix3Xd& x, double theta) {
  Penetration worst;
  const bool hinge = problem.hinge.has_value();
  const Eigen::Vector3d n =
      hinge ? Eigen::Vector3d(problem.hinge->axis_direction.normalized()) : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d c = hinge ? problem.hinge->axis_point : Eigen::Vector3d::Zero();
  const Eigen::Matrix3d R = hinge ? rotation(n, theta) : Eigen::Matrix3d::Identity();
  for (const ContactCapsule& cap : problem.contacts) {
    const bool carried = hinge && cap.moves_with_hinge;
    for (int a : problem.mesh.node_set(cap.node_set)) {
      const Eigen::Vector3d y = carried ? Eigen::Vector3d(c + R.transpose() * (x.col(a) - c))
                                        : Eigen::Vector3d(x.col(a));
      const double depth = cap.radius - (y - closest_point_on_segment(cap.a, cap.b, y)).norm();
      if (depth > 0.0) {
        ++worst.nodes_in_contact;
        if (depth > worst.depth) {
          worst.depth = depth;
          worst.node = a;
          worst.capsule = cap.name;
        }
      }
    }
  }
  return worst;
}

int push_out_of_capsules(const Problem& problem, Eigen::Matrix3Xd& x, double theta, double keep_depth) {
  const Mesh& mesh = problem.mesh;
  std::vector<char> held(mesh.num_nodes(), 0);
  if (problem.hinge)
    for (int a : mesh.node_set(problem.hinge->node_set)) held[a] = 1;
  for (const DirichletCondition& d : problem.dirichlet)
    if (d.fixed[0] || d.fixed[1] || d.fixed[2])
      for (int a : mesh.node_set(d.node_set)) held[a] = 1;
  const bool hinge = problem.hinge.has_value();
  const Eigen::Vector3d n =
      hinge ? Eigen::Vector3d(problem.hinge->axis_direction.normalized()) : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d c = hinge ? problem.hinge->axis_point : Eigen::Vector3d::Zero();
  const Eigen::Matrix3d R = hinge ? rotation(n, theta) : Eigen::Matrix3d::Identity();
  std::vector<std::vector<int>> tets_of(mesh.num_nodes());
  for (int e = 0; e < mesh.num_tets(); ++e)
    for (int a : mesh.tets[e]) tets_of[a].push_back(e);
  // Every tet around node a keeps at least kMinVolumeRatio of its reference volume.
  constexpr double kMinVolumeRatio = 0.2;
  auto around_valid = [&](int a) {
    for (int e : tets_of[a]) {
      const auto& t = mesh.tets[e];
      Eigen::Matrix3d now;
      for (int k = 0; k < 3; ++k) now.col(k) = x.col(t[k + 1]) - x.col(t[0]);
      if (now.determinant() / 6.0 < kMinVolumeRatio * tet_volume(mesh.nodes, t)) return false;
    }
    return true;
  };
  int moved = 0;
  for (const ContactCapsule& cap : problem.contacts) {
    const bool carried = hinge && cap.moves_with_hinge;
    for (int a : mesh.node_set(cap.node_set)) {
      if (held[a]) continue;
      const Eigen::Vector3d y = carried ? Eigen::Vector3d(c + R.transpose() * (x.col(a) - c))
                                        : Eigen::Vector3d(x.col(a));
      const Eigen::Vector3d p = closest_point_on_segment(cap.a, cap.b, y);
      const double d = (y - p).norm();
      const double target = std::max(cap.radius - keep_depth, 0.0);
      if (d >= target || d == 0.0) continue;
      const Eigen::Vector3d out = p + (y - p) * (target / d);
      const Eigen::Vector3d from = x.col(a);
      const Eigen::Vector3d to = carried ? Eigen::Vector3d(c + R * (out - c)) : out;
      // A surface node pushed further than the thickness of its tets would turn them inside out:
      // it goes only as far as they stay valid (halving the move up to four times), Newton
      // takes the rest.
      for (double share = 1.0; share > 0.05; share *= 0.5) {
        x.col(a) = from + share * (to - from);
        if (around_valid(a)) break;
        x.col(a) = from;
      }
      if (x.col(a) != from) ++moved;
    }
  }
  return moved;
}

}  // namespace prestretch::fe
