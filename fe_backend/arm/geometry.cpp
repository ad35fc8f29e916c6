#include "fe_backend/arm/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

namespace prestretch::arm {

namespace {
constexpr double kPi = 3.14159265358979323846;
double rad(double deg) { return deg * kPi / 180.0; }

// Centripetal Catmull-Rom (α = 1/2; Yuksel, Schaefer & Keyser 2011): C¹, passes through the
// control points and does not overshoot or self-intersect within a segment, unlike the uniform
// variant. End tangents from reflected phantom points.
std::vector<Eigen::Vector3d> catmull_rom(const std::vector<Eigen::Vector3d>& p, int per_segment) {
  const int n = static_cast<int>(p.size());
  std::vector<Eigen::Vector3d> q;
  q.reserve(static_cast<std::size_t>(n + 2));
  q.push_back(2.0 * p[0] - p[1]);
  q.insert(q.end(), p.begin(), p.end());
  q.push_back(2.0 * p[n - 1] - p[n - 2]);
  std::vector<Eigen::Vector3d> out{p[0]};
  for (int i = 1; i + 2 < static_cast<int>(q.size()); ++i) {
    const Eigen::Vector3d &P0 = q[i - 1], &P1 = q[i], &P2 = q[i + 1], &P3 = q[i + 2];
    const double t0 = 0.0, t1 = t0 + std::sqrt((P1 - P0).norm()), t2 = t1 + std::sqrt((P2 - P1).norm()),
                 t3 = t2 + std::sqrt((P3 - P2).norm());
    for (int k = 1; k <= per_segment; ++k) {
      const double t = t1 + (t2 - t1) * k / per_segment;
      const Eigen::Vector3d A1 = (t1 - t) / (t1 - t0) * P0 + (t - t0) / (t1 - t0) * P1;
      const Eigen::Vector3d A2 = (t2 - t) / (t2 - t1) * P1 + (t - t1) / (t2 - t1) * P2;
      const Eigen::Vector3d A3 = (t3 - t) / (t3 - t2) * P2 + (t - t2) / (t3 - t2) * P3;
      const Eigen::Vector3d B1 = (t2 - t) / (t2 - t0) * A1 + (t - t0) / (t2 - t0) * A2;
      const Eigen::Vector3d B2 = (t3 - t) / (t3 - t1) * A2 + (t - t1) / (t3 - t1) * A3;
      out.push_back((t2 - t) / (t2 - t1) * B1 + (t - t1) / (t2 - t1) * B2);
    }
  }
  return out;
}

// Smooth step from a tendon section (u = 0) to the belly section (u = 1) across a transition
// zone, with zero slope at both ends.
double smooth_step(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3.0 - 2.0 * u);
}
}  // namespace

const std::array<std::string, 5>& region_parts() {
  static const std::array<std::string, 5> parts{"tendon_proximal", "transition_proximal", "belly",
                                                "transition_distal", "tendon_distal"};
  return parts;
}

Eigen::Matrix3d axis_rotation(const Eigen::Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

double capsule_distance(const Capsule& c, const Eigen::Vector3d& p) {
  const Eigen::Vector3d ab = c.b - c.a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - c.a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (c.a + t * ab)).norm() - c.radius;
}

double Section::area() const { return kPi * wide * thin; }

Tube::Tube(const TubeSpec& spec, int samples) : spec_(spec) {
  if (spec.control.size() < 2) throw std::invalid_argument("tube '" + spec.name + "': need at least two control points");
  for (std::size_t i = 1; i < spec.control.size(); ++i)
    if (!((spec.control[i] - spec.control[i - 1]).norm() > 1e-6))
      throw std::invalid_argument("tube '" + spec.name + "': control points " + std::to_string(i - 1) + " and " +
                                  std::to_string(i) + " coincide");
  for (const Section* sec : {&spec.belly, &spec.tendon_proximal, &spec.tendon_distal})
    if (!(sec->wide > 0 && sec->thin > 0))
      throw std::invalid_argument("tube '" + spec.name + "': section semi-axes must be positive");
  double sum = 0.0;
  for (double f : spec.region_fraction) {
    if (!(f > 0)) throw std::invalid_argument("tube '" + spec.name + "': region fractions must be positive");
    sum += f;
  }
  if (std::abs(sum - 1.0) > 1e-9) throw std::invalid_argument("tube '" + spec.name + "': region fractions must sum to 1");
  // Dense spline, then resampled uniformly in arc length.
  const auto dense = catmull_rom(spec.control, 200);
  std::vector<double> arc(dense.size(), 0.0);
  for (std::size_t i = 1; i < dense.size(); ++i) arc[i] = arc[i - 1] + (dense[i] - dense[i - 1]).norm();
  length_ = arc.back();
  s_.resize(samples + 1);
  c_.resize(samples + 1);
  std::size_t j = 0;
  for (int k = 0; k <= samples; ++k) {
    const double s = length_ * k / samples;
    while (j + 2 < dense.size() && arc[j + 1] < s) ++j;
    const double f = std::clamp((s - arc[j]) / std::max(arc[j + 1] - arc[j], 1e-300), 0.0, 1.0);
    s_[k] = s;
    c_[k] = (1 - f) * dense[j] + f * dense[j + 1];
  }
  c_.front() = spec.control.front();
  c_.back() = spec.control.back();
  t_.resize(samples + 1);
  for (int k = 0; k <= samples; ++k) {
    const int a = std::max(0, k - 1), b = std::min(samples, k + 1);
    t_[k] = (c_[b] - c_[a]).normalized();
  }
  cuts_[0] = 0.0;
  for (int r = 0; r < 5; ++r) cuts_[r + 1] = cuts_[r] + spec.region_fraction[r] * length_;
  cuts_[5] = length_;
}

int Tube::locate(double s) const {
  const int n = static_cast<int>(s_.size()) - 1;
  return std::clamp(static_cast<int>(std::floor(s / length_ * n)), 0, n - 1);
}

Eigen::Vector3d Tube::centre(double s) const {
  const int k = locate(s);
  const double f = std::clamp((s - s_[k]) / (s_[k + 1] - s_[k]), 0.0, 1.0);
  return (1 - f) * c_[k] + f * c_[k + 1];
}

Eigen::Matrix3d Tube::frame(double s) const {
  const int k = locate(s);
  const double f = std::clamp((s - s_[k]) / (s_[k + 1] - s_[k]), 0.0, 1.0);
  const Eigen::Vector3d T = ((1 - f) * t_[k] + f * t_[k + 1]).normalized();
  // N: the medio-lateral direction (z) made normal to the centreline; no muscle runs along z.
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d N = (z - z.dot(T) * T).normalized();
  Eigen::Matrix3d F;
  F.col(0) = T;
  F.col(1) = N;
  F.col(2) = T.cross(N);
  return F;
}

Section Tube::section(double s) const {
  // The belly keeps its section, of area PCSA, from one transition zone to the other; the
  // sections change only in the transition zones. PCSA is the muscle's volume over its fibre
  // length, the section its fibres share along their whole length. A belly tapering towards its
  // ends put the same force through about half that section there: the brachialis' distal eighth
  // was pulled past the plateau of the force-length curve at LS-6 and carried its force
  // passively (docs/arm_geometry.md).
  const double c1 = cuts_[1], c2 = cuts_[2], c3 = cuts_[3], c4 = cuts_[4];
  const Section& b = spec_.belly;
  if (s >= c2 && s <= c3) return b;
  const bool proximal = s < c2;
  const Section& t = proximal ? spec_.tendon_proximal : spec_.tendon_distal;
  const double g = smooth_step(proximal ? (s - c1) / (c2 - c1) : (c4 - s) / (c4 - c3));
  return {t.wide + g * (b.wide - t.wide), t.thin + g * (b.thin - t.thin)};
}

Eigen::Vector3d Tube::point(double s, double xi, double eta) const {
  const Eigen::Matrix3d F = frame(s);
  const Section sec = section(s);
  return centre(s) + sec.wide * xi * F.col(1) + sec.thin * eta * F.col(2);
}

double Tube::normalised_radius(const Eigen::Vector3d& p, double* s_out) const {
  const int n = static_cast<int>(s_.size()) - 1;
  int best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (int k = 0; k <= n; ++k) {
    const double d = (p - c_[k]).squaredNorm();
    if (d < best_d) { best_d = d; best = k; }
  }
  // Foot of the normal plane: the zero of g(s) = (p − c(s))·T(s) next to the nearest sample.
  auto g = [&](int k) { return (p - c_[k]).dot(t_[k]); };
  double s = s_[best];
  const double g0 = g(best);
  if (g0 > 0) {
    if (best == n) return std::numeric_limits<double>::infinity();
    const double g1 = g(best + 1);
    s = g1 < 0 ? s_[best] + (s_[best + 1] - s_[best]) * g0 / (g0 - g1) : s_[best + 1];
  } else if (g0 < 0) {
    if (best == 0) return std::numeric_limits<double>::infinity();
    const double gm = g(best - 1);
    s = gm > 0 ? s_[best - 1] + (s_[best] - s_[best - 1]) * gm / (gm - g0) : s_[best - 1];
  }
  if (s_out) *s_out = s;
  const Eigen::Matrix3d F = frame(s);
  const Section sec = section(s);
  const Eigen::Vector3d d = p - centre(s);
  const double u = d.dot(F.col(1)) / sec.wide, v = d.dot(F.col(2)) / sec.thin;
  return std::sqrt(u * u + v * v);
}

Eigen::Vector3d ArmGeometry::to_reference(const Eigen::Vector3d& extended) const {
  return hinge_point + axis_rotation(hinge_axis, rad(theta_ini_deg)) * (extended - hinge_point);
}

ArmGeometry ArmGeometry::standard() {
  ArmGeometry g;
  // Epicondylar axis: 3.5° off z in the frontal plane, the lateral end higher (the carrying
  // angle of the extended arm).
  g.hinge_axis = Eigen::Vector3d(0.0, std::sin(rad(3.5)), std::cos(rad(3.5)));
  const Eigen::Vector3d& e = g.hinge_axis;
  auto F = [&](double x, double y, double z) { return g.to_reference({x, y, z}); };

  // Bones. Humerus: shaft (posterior of the elbow centre, as the arm26 origins on its surface
  // imply) and the condyles (trochlea + capitulum) along the hinge axis.
  g.humerus = {{"humerus_shaft", {-6.0, 30.0, 1.0}, {-6.0, 285.0, 0.0}, 9.0},
               {"humerus_condyles", -20.0 * e, 11.0 * e, 12.5}};
  // Ulna (medial) and radius (lateral), given extended and moved to the reference pose.
  g.forearm = {{"ulna", F(-3.0, -22.0, -10.0), F(0.0, -255.0, -18.0), 7.0},
               {"radius", F(3.0, -30.0, 13.0), F(6.0, -240.0, 16.0), 6.0}};
  g.forearm_centre_of_mass = F(0.0, -181.5, 0.0);   // OpenSim arm26, 181.5 mm distal

  // Triceps wraps a 16 mm cylinder about the hinge axis: its distal tendon (thin semi-axis 4 mm)
  // lies on it, centreline at 16 + 4 + 0.5 mm, from the posterior tangent point (angle 180°
  // in the x-y plane) round to the olecranon (extended-pose insertion (−22, 8): 222° in the
  // reference pose).
  const double wrap = g.triceps_wrap_radius + 4.0 + 0.5;
  auto on_wrap = [&](double angle_deg, double along) {
    const double a = rad(angle_deg);
    const Eigen::Vector3d u(std::cos(a), std::sin(a), 0.0);
    const Eigen::Vector3d radial = (u - u.dot(e) * e).normalized();
    return Eigen::Vector3d(wrap * radial + along * e);
  };
  std::vector<Eigen::Vector3d> triceps{{-32.0, 262.0, -3.0}, {-38.0, 185.0, 0.0}, {-38.0, 64.0, 0.0},
                                       {-wrap - 1.0, 28.0, 0.0}};
  for (double a = 180.0; a <= 222.0 + 1e-9; a += 10.5) triceps.push_back(on_wrap(a, 0.0));

  // PCSA (DESIGN.md): the belly section area. Tendon pre-stretches: paper Table 4.
  // (role, control points, belly, tendon proximal, tendon distal, region fractions, PCSA, Table 4)
  g.muscles = {
      {"anconeus", "an", MuscleRole::extensor,
       {{-16.0, 6.0, 36.0}, {-9.0, -10.0, 37.0}, F(-15.0, -30.0, 32.0)},
       {9.0, 7.1}, {6.0, 3.0}, {6.0, 3.0}, {0.12, 0.12, 0.52, 0.12, 0.12}, 200.0, 0.00675, 0.01161},
      {"biceps", "bi", MuscleRole::flexor,
       {{14.0, 282.0, -14.0}, {27.0, 215.0, -8.0}, {38.0, 145.0, -4.0}, {46.0, 80.0, 0.0}, {47.0, 32.0, 3.0},
        F(11.0, -48.0, 6.0)},
       {16.0, 9.15}, {4.0, 3.0}, {5.0, 3.0}, {0.18, 0.08, 0.44, 0.08, 0.22}, 460.0, 0.00805, 0.03005},
      {"brachialis", "ba", MuscleRole::flexor,
       {{10.0, 116.0, -2.0}, {19.0, 78.0, -2.0}, {23.0, 38.0, -3.0}, F(8.0, -24.0, -4.0)},
       {22.0, 10.13}, {9.0, 3.0}, {6.0, 3.0}, {0.06, 0.08, 0.66, 0.08, 0.12}, 700.0, 0.00145, 0.00822},
      {"brachioradialis", "br", MuscleRole::flexor,
       {{0.0, 65.0, 25.0}, {16.0, 32.0, 28.0},
        F(26.0, -40.0, 27.0), F(20.0, -120.0, 24.0), F(18.0, -236.0, 20.0)},
       {6.8, 5.6}, {4.0, 3.0}, {3.5, 2.5}, {0.06, 0.08, 0.46, 0.12, 0.28}, 120.0, 0.00168, 0.01674},
      {"triceps", "tr", MuscleRole::extensor, triceps,
       {30.0, 15.8}, {12.0, 4.0}, {12.0, 4.0}, {0.05, 0.06, 0.57, 0.1, 0.22}, 1490.0, 0.0095, 0.0146},
  };
  return g;
}

TubeResolution tube_resolution(const std::string& muscle, MeshLevel level) {
  // {rings, layers}: coarse ≈ 7.4k tets in all; medium ≈ 58k; fine ≈ 643k, shared among the
  // muscles about as in paper Table 1 (anconeus 52k, biceps 68k, brachialis 185k,
  // brachioradialis 61k, triceps 272k).
  static const std::map<std::string, std::array<TubeResolution, 3>> table{
      {"anconeus", {{{2, 8}, {4, 16}, {8, 45}}}},
      {"biceps", {{{2, 20}, {4, 40}, {8, 60}}}},
      {"brachialis", {{{2, 14}, {5, 24}, {12, 72}}}},
      {"brachioradialis", {{{2, 20}, {3, 48}, {6, 95}}}},
      {"triceps", {{{3, 18}, {6, 36}, {13, 90}}}},
  };
  const auto it = table.find(muscle);
  const int index = level == MeshLevel::coarse ? 0 : level == MeshLevel::medium ? 1 : 2;
  if (it == table.end()) throw std::invalid_argument("no mesh resolution for muscle '" + muscle + "'");
  return it->second[static_cast<std::size_t>(index)];
}

fe::Mesh mesh_tube(const Tube& tube, const TubeResolution& res) {
  const std::string& name = tube.spec().name;
  if (res.rings < 1 || res.layers < 5)
    throw std::invalid_argument("tube '" + name + "': need rings >= 1 and layers >= 5");
  fe::DiscTriangulation unit = fe::unit_disc(res.rings);
  if (res.exact_area) {
    double area = 0.0;
    for (const auto& t : unit.triangles) {
      const Eigen::Vector2d a = unit.points[t[1]] - unit.points[t[0]], b = unit.points[t[2]] - unit.points[t[0]];
      area += 0.5 * std::abs(a.x() * b.y() - a.y() * b.x());
    }
    for (auto& q : unit.points) q *= std::sqrt(M_PI / area);
  }
  const auto& disc = unit.points;
  const auto& tris = unit.triangles;

  // Axial layers: each region gets layers in proportion to ∫ ds / sqrt(wide thin) (thin tendons
  // get thinner layers, keeping the element aspect ratio even), at least one, largest remainder.
  const auto& cuts = tube.cuts();
  const int samples = 400;
  std::array<std::vector<double>, 5> cum;
  std::array<double, 5> weight{};
  for (int r = 0; r < 5; ++r) {
    cum[r].assign(samples + 1, 0.0);
    const double a = cuts[r], b = cuts[r + 1];
    for (int q = 0; q < samples; ++q) {
      const Section sec = tube.section(a + (q + 0.5) * (b - a) / samples);
      cum[r][q + 1] = cum[r][q] + (b - a) / samples / std::sqrt(sec.wide * sec.thin);
    }
    weight[r] = cum[r].back();
  }
  const double total = weight[0] + weight[1] + weight[2] + weight[3] + weight[4];
  std::array<int, 5> count{};
  std::array<double, 5> remainder{};
  int assigned = 0;
  for (int r = 0; r < 5; ++r) {
    const double exact = res.layers * weight[r] / total;
    count[r] = std::max(1, static_cast<int>(std::floor(exact)));
    remainder[r] = exact - std::floor(exact);
    assigned += count[r];
  }
  while (assigned < res.layers) {
    const int r = static_cast<int>(std::max_element(remainder.begin(), remainder.end()) - remainder.begin());
    ++count[r];
    remainder[r] = -1.0;
    ++assigned;
  }
  std::vector<double> zs{0.0};
  std::vector<int> layer_region;
  for (int r = 0; r < 5; ++r) {
    const double a = cuts[r], b = cuts[r + 1];
    for (int l = 1; l <= count[r]; ++l) {
      if (l == count[r]) {
        zs.push_back(b);
      } else {
        const double target = cum[r].back() * l / count[r];
        const auto it = std::lower_bound(cum[r].begin(), cum[r].end(), target);
        const int q = std::clamp(static_cast<int>(it - cum[r].begin()), 1, samples);
        const double f = (target - cum[r][q - 1]) / (cum[r][q] - cum[r][q - 1]);
        zs.push_back(a + (q - 1 + f) * (b - a) / samples);
      }
      layer_region.push_back(r);
    }
  }

  const int nd = static_cast<int>(disc.size()), nl = static_cast<int>(zs.size());
  fe::Mesh mesh;
  for (const auto& part : region_parts()) mesh.region_names.push_back(name + "." + part);
  mesh.nodes.resize(3, nd * nl);
  Eigen::Matrix3Xd straight(3, nd * nl);   // the unmapped prism stack, to orient the tets
  for (int l = 0; l < nl; ++l)
    for (int i = 0; i < nd; ++i) {
      mesh.nodes.col(l * nd + i) = tube.point(zs[l], disc[i].x(), disc[i].y());
      straight.col(l * nd + i) = Eigen::Vector3d(disc[i].x(), disc[i].y(), zs[l]);
    }
  for (int l = 0; l + 1 < nl; ++l)
    for (const auto& tri : tris) {
      for (std::array<int, 4> t : fe::prism_tets(tri, l, nd)) {
        if (fe::tet_volume(straight, t) < 0.0) std::swap(t[1], t[2]);
        if (!(fe::tet_volume(mesh.nodes, t) > 0.0))
          throw std::runtime_error("tube '" + name + "': the sweep inverts an element at arc length " +
                                   std::to_string(zs[l]) + " mm (centreline bends tighter than the section)");
        mesh.tets.push_back(t);
        mesh.tet_region.push_back(layer_region[l]);
      }
    }
  auto& origin = mesh.node_sets[name + ".origin"];
  auto& insertion = mesh.node_sets[name + ".insertion"];
  for (int i = 0; i < nd; ++i) {
    origin.push_back(i);
    insertion.push_back((nl - 1) * nd + i);
  }
  // Boundary faces (faces of one tet only), outward, split into origin, insertion and surface.
  std::map<std::array<int, 3>, std::pair<std::array<int, 3>, int>> faces;
  for (const auto& t : mesh.tets) {
    static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};   // outward
    for (const auto& f : kFace) {
      const std::array<int, 3> tri{t[f[0]], t[f[1]], t[f[2]]};
      std::array<int, 3> key = tri;
      std::sort(key.begin(), key.end());
      auto [it, inserted] = faces.emplace(key, std::make_pair(tri, 1));
      if (!inserted) ++it->second.second;
    }
  }
  auto& fo = mesh.face_sets[name + ".origin"];
  auto& fi = mesh.face_sets[name + ".insertion"];
  auto& fs = mesh.face_sets[name + ".surface"];
  auto& surface = mesh.node_sets[name + ".surface"];
  for (const auto& [key, value] : faces) {
    if (value.second != 1) continue;
    const auto& tri = value.first;
    if (key[2] < nd) fo.push_back(tri);
    else if (key[0] >= (nl - 1) * nd) fi.push_back(tri);
    else {
      fs.push_back(tri);
      surface.insert(surface.end(), tri.begin(), tri.end());
    }
  }
  std::sort(surface.begin(), surface.end());
  surface.erase(std::unique(surface.begin(), surface.end()), surface.end());
  return mesh;
}

}  // namespace prestretch::arm
