// The synthetic elbow geometry, its Laplace fibre fields, read_arm and the model files.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "fe_backend/arm/arm_files.hpp"
#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/geometry.hpp"
#include "fe_backend/fe/laplace.hpp"
#include "fe_backend/fe/mesh.hpp"

namespace arm = prestretch::arm;
namespace fe = prestretch::fe;
namespace fs = std::filesystem;

namespace {
constexpr double kPi = 3.14159265358979323846;

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / kPi;
}

Eigen::Vector3d centroid(const fe::Mesh& mesh, int e) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i : mesh.tets[e]) c += mesh.nodes.col(i);
  return c / 4.0;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("prestretch_test_arm_geometry_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

const arm::ArmModel& coarse() {
  static const arm::ArmModel model = arm::build_arm({arm::MeshLevel::coarse});
  return model;
}

// Tets of muscle m.
std::vector<int> muscle_tets(const arm::ArmModel& model, std::size_t m, const std::string& only_part = "") {
  std::set<int> regions;
  for (const auto& part : arm::region_parts())
    if (only_part.empty() || part == only_part) regions.insert(model.mesh.region(model.muscles[m].region(part)));
  std::vector<int> out;
  for (int e = 0; e < model.mesh.num_tets(); ++e)
    if (regions.count(model.mesh.tet_region[e])) out.push_back(e);
  return out;
}

// Mesh volume of muscle m (mm³), or of one of its parts.
double muscle_volume(const arm::ArmModel& model, std::size_t m, const std::string& only_part = "") {
  double v = 0.0;
  for (int e : muscle_tets(model, m, only_part)) v += fe::tet_volume(model.mesh.nodes, model.mesh.tets[e]);
  return v;
}

std::vector<int> muscle_nodes(const arm::ArmModel& model, std::size_t m) {
  std::set<int> nodes;
  for (int e : muscle_tets(model, m)) nodes.insert(model.mesh.tets[e].begin(), model.mesh.tets[e].end());
  return {nodes.begin(), nodes.end()};
}
}  // namespace

// ---------------------------------------------------------------- Laplace (FE core)

TEST(Laplace, StraightBoxGivesTheExactLinearFieldAndAxisDirection) {
  // u = z / Lz solves the problem exactly and P1 elements reproduce it: nodal values and the
  // direction are exact to rounding.
  const fe::Mesh box = fe::box_mesh({0, 0, 0}, {2, 3, 10}, 3, 4, 9);
  const auto r = fe::solve_laplace(box.nodes, box.tets, box.node_set("zmin"), box.node_set("zmax"));
  for (int i = 0; i < box.num_nodes(); ++i) EXPECT_NEAR(r.u[i], box.nodes(2, i) / 10.0, 1e-12);
  ASSERT_EQ(r.direction.size(), box.tets.size());
  for (const auto& d : r.direction) EXPECT_NEAR((d - Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-10);
  EXPECT_LT(r.summary.residual_inf, 1e-12);
  // Another axis and other values: u = 2 + 3 x / 2 on xmin -> xmax.
  const auto rx = fe::solve_laplace(box.nodes, box.tets, box.node_set("xmin"), box.node_set("xmax"), {2.0, 5.0});
  for (int i = 0; i < box.num_nodes(); ++i) EXPECT_NEAR(rx.u[i], 2.0 + 1.5 * box.nodes(0, i), 1e-11);
  for (const auto& d : rx.direction) EXPECT_NEAR((d - Eigen::Vector3d::UnitX()).norm(), 0.0, 1e-10);
}

TEST(Laplace, BentTubeFollowsTheCentrelineOfTheTorus) {
  // A tube of constant circular section bent on a quarter circle (radius 60 mm, section 8 mm)
  // is a piece of a torus: u = φ / (π/2) (φ the angle about the bend axis) is harmonic, takes
  // 0 and 1 on the end planes and has zero normal flux on the lateral surface, so the exact
  // fibre is the circumferential direction e_φ. The discrete field must approach it.
  arm::TubeSpec spec;
  spec.name = "bent";
  for (int k = 0; k <= 12; ++k) {
    const double phi = 0.5 * kPi * k / 12;
    spec.control.emplace_back(60.0 * std::cos(phi), 60.0 * std::sin(phi), 0.0);
  }
  spec.belly = spec.tendon_proximal = spec.tendon_distal = {8.0, 8.0};
  spec.region_fraction = {0.1, 0.1, 0.6, 0.1, 0.1};
  const arm::Tube tube(spec);
  EXPECT_NEAR(tube.length(), 60.0 * kPi / 2, 0.05);
  const fe::Mesh mesh = arm::mesh_tube(tube, {4, 40});
  fe::check_mesh(mesh);
  const auto r = fe::solve_laplace(mesh.nodes, mesh.tets, mesh.node_set("bent.origin"), mesh.node_set("bent.insertion"));
  double worst_u = 0.0;
  for (int i = 0; i < mesh.num_nodes(); ++i) {
    const double phi = std::atan2(mesh.nodes(1, i), mesh.nodes(0, i));
    worst_u = std::max(worst_u, std::abs(r.u[i] - phi / (0.5 * kPi)));
  }
  EXPECT_LT(worst_u, 0.01);
  double worst = 0.0, sum = 0.0;
  for (int e = 0; e < mesh.num_tets(); ++e) {
    const Eigen::Vector3d c = centroid(mesh, e);
    const Eigen::Vector3d e_phi(-c.y(), c.x(), 0.0);
    EXPECT_NEAR(r.direction[e].norm(), 1.0, 1e-12);
    const double a = angle_deg(r.direction[e], e_phi);
    worst = std::max(worst, a);
    sum += a;
  }
  EXPECT_LT(worst, 5.0);
  EXPECT_LT(sum / mesh.num_tets(), 1.5);
}

TEST(ArmGeometry, TubeRejectsBadSpecs) {
  arm::TubeSpec spec;
  spec.name = "bad";
  spec.control = {{0, 0, 0}, {0, 0, 0}, {0, -50, 0}};
  EXPECT_THROW(arm::Tube{spec}, std::invalid_argument);   // coincident control points
  spec.control = {{0, 0, 0}, {0, -50, 0}};
  spec.belly = {0.0, 3.0};
  EXPECT_THROW(arm::Tube{spec}, std::invalid_argument);   // zero section
  spec.belly = {3.0, 3.0};
  spec.region_fraction = {0.1, 0.1, 0.5, 0.1, 0.1};
  EXPECT_THROW(arm::Tube{spec}, std::invalid_argument);   // fractions sum to 0.9
  spec.region_fraction = {0.1, 0.1, 0.6, 0.1, 0.1};
  const arm::Tube ok(spec);
  EXPECT_NEAR(ok.length(), 50.0, 1e-9);
  EXPECT_THROW(arm::mesh_tube(ok, {2, 3}), std::invalid_argument);   // fewer layers than regions
}

TEST(Laplace, BadInputIsRejected) {
  const fe::Mesh box = fe::box_mesh({0, 0, 0}, {1, 1, 1}, 2, 2, 2);
  EXPECT_THROW(fe::solve_laplace(box.nodes, box.tets, {}, box.node_set("zmax")), std::invalid_argument);
  EXPECT_THROW(fe::solve_laplace(box.nodes, box.tets, box.node_set("xmin"), box.node_set("zmax")),
               std::invalid_argument);   // the sets share the edge x = 0, z = 1
  // Two disjoint boxes, Dirichlet values on the first only: the second floats (singular).
  fe::Mesh two = box;
  const fe::Mesh other = fe::box_mesh({5, 0, 0}, {6, 1, 1}, 2, 2, 2);
  const int n0 = two.num_nodes();
  two.nodes.conservativeResize(3, n0 + other.num_nodes());
  two.nodes.rightCols(other.num_nodes()) = other.nodes;
  for (auto t : other.tets) {
    for (int& i : t) i += n0;
    two.tets.push_back(t);
  }
  try {
    fe::solve_laplace(two.nodes, two.tets, box.node_set("zmin"), box.node_set("zmax"));
    FAIL() << "expected a singular-problem error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("touches neither"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- geometry

TEST(ArmGeometry, BonesHingeAndForearmCentreOfMass) {
  const auto& m = coarse();
  EXPECT_NEAR(angle_deg(m.hinge_axis, Eigen::Vector3d::UnitZ()), 3.5, 1e-9);
  EXPECT_NEAR(m.hinge_axis.norm(), 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.theta_ini_deg, 62.1);
  EXPECT_DOUBLE_EQ(m.forearm_mass_t, 1.534e-3);
  // Centre of mass 181.5 mm from the elbow, on the forearm turned Θ_ini = 62.1° from the extended
  // pose (−y) about the hinge axis.
  const Eigen::Vector3d com = m.forearm_centre_of_mass - m.hinge_point;
  EXPECT_NEAR(com.norm(), 181.5, 1e-9);
  auto in_plane = [&](const Eigen::Vector3d& v) { return Eigen::Vector3d(v - v.dot(m.hinge_axis) * m.hinge_axis); };
  const Eigen::Vector3d down = in_plane(-Eigen::Vector3d::UnitY()), c = in_plane(com);
  const double signed_angle = std::atan2(down.cross(c).dot(m.hinge_axis), down.dot(c)) * 180.0 / kPi;
  EXPECT_NEAR(signed_angle, 62.1, 1e-9);
  EXPECT_GT(com.x(), 0.0);   // flexed: the hand is anterior
  ASSERT_EQ(m.humerus.size(), 2u);
  ASSERT_EQ(m.forearm.size(), 2u);
}

TEST(ArmGeometry, CoarseMeshIsValidWithFiveMusclesOfFiveRegions) {
  const auto& m = coarse();
  fe::check_mesh(m.mesh);
  EXPECT_LE(m.mesh.num_tets(), 8000);
  EXPECT_GE(m.mesh.num_tets(), 3000);
  const std::vector<std::string> names{"anconeus", "biceps", "brachialis", "brachioradialis", "triceps"};
  const std::vector<std::string> keys{"an", "bi", "ba", "br", "tr"};
  ASSERT_EQ(m.muscles.size(), 5u);
  ASSERT_EQ(m.mesh.region_names.size(), 25u);
  std::vector<int> all_origins, all_insertions;
  for (std::size_t k = 0; k < 5; ++k) {
    EXPECT_EQ(m.muscles[k].name, names[k]);
    EXPECT_EQ(m.muscles[k].key, keys[k]);
    for (const auto& part : arm::region_parts()) EXPECT_FALSE(muscle_tets(m, k, part).empty()) << names[k] << "." << part;
    const auto& o = m.mesh.node_set(m.muscles[k].origin_set());
    const auto& i = m.mesh.node_set(m.muscles[k].insertion_set());
    EXPECT_FALSE(o.empty());
    EXPECT_EQ(o.size(), i.size());
    all_origins.insert(all_origins.end(), o.begin(), o.end());
    all_insertions.insert(all_insertions.end(), i.begin(), i.end());
    // The origin face lies in tendon_proximal tets, the insertion face in tendon_distal ones.
    std::set<int> tp, td;
    for (int e : muscle_tets(m, k, "tendon_proximal")) tp.insert(m.mesh.tets[e].begin(), m.mesh.tets[e].end());
    for (int e : muscle_tets(m, k, "tendon_distal")) td.insert(m.mesh.tets[e].begin(), m.mesh.tets[e].end());
    for (int n : o) EXPECT_TRUE(tp.count(n));
    for (int n : i) EXPECT_TRUE(td.count(n));
  }
  std::sort(all_origins.begin(), all_origins.end());
  std::sort(all_insertions.begin(), all_insertions.end());
  EXPECT_EQ(m.mesh.node_set("humerus"), all_origins);
  EXPECT_EQ(m.mesh.node_set("forearm"), all_insertions);
  // Separate bodies: no node belongs to two muscles.
  std::vector<int> owner(m.mesh.num_nodes(), -1);
  for (std::size_t k = 0; k < 5; ++k)
    for (int n : muscle_nodes(m, k)) {
      EXPECT_EQ(owner[n], -1);
      owner[n] = static_cast<int>(k);
    }
  // Table 4 pre-stretches.
  EXPECT_DOUBLE_EQ(m.muscles[1].tendon_prestretch, 0.00805);
  EXPECT_DOUBLE_EQ(m.muscles[4].transition_prestretch, 0.0146);
}

TEST(ArmGeometry, MusclesClearTheBonesAndEachOther) {
  const auto& m = coarse();
  const auto g = arm::ArmGeometry::standard();
  std::vector<arm::Capsule> bones = m.humerus;
  bones.insert(bones.end(), m.forearm.begin(), m.forearm.end());
  std::vector<arm::Tube> tubes;
  for (const auto& s : g.muscles) tubes.emplace_back(s);
  for (std::size_t k = 0; k < 5; ++k) {
    const auto nodes = muscle_nodes(m, k);
    for (const auto& bone : bones) {
      double closest = 1e9;
      for (int n : nodes) closest = std::min(closest, arm::capsule_distance(bone, m.mesh.nodes.col(n)));
      EXPECT_GE(closest, 0.2) << m.muscles[k].name << " vs " << bone.name;
    }
    for (std::size_t j = 0; j < 5; ++j) {
      if (j == k) continue;
      double rho = 1e9;
      for (int n : nodes) rho = std::min(rho, tubes[j].normalised_radius(m.mesh.nodes.col(n)));
      EXPECT_GT(rho, 1.0) << m.muscles[k].name << " has a node inside " << m.muscles[j].name;
    }
  }
}

TEST(ArmGeometry, TubeSectionsMatchThePcsaAndTricepsWrapsItsCylinder) {
  const auto g = arm::ArmGeometry::standard();
  const auto& m = coarse();
  for (std::size_t k = 0; k < g.muscles.size(); ++k) {
    const arm::Tube tube(g.muscles[k]);
    const auto& cuts = tube.cuts();
    // The section peaks mid-way between the tendons with area = PCSA.
    const double mid = 0.5 * (cuts[1] + cuts[4]);
    EXPECT_NEAR(tube.section(mid).area(), g.muscles[k].pcsa_mm2, 0.01 * g.muscles[k].pcsa_mm2) << g.muscles[k].name;
    for (double s = 0; s <= tube.length(); s += tube.length() / 50) EXPECT_LE(tube.section(s).area(), g.muscles[k].pcsa_mm2 * 1.01);
    // Tendons are thinner than the belly.
    EXPECT_LT(tube.section(0.5 * cuts[1]).area(), 0.5 * g.muscles[k].pcsa_mm2);
    EXPECT_LT(tube.section(0.5 * (cuts[4] + cuts[5])).area(), 0.5 * g.muscles[k].pcsa_mm2);
    // The mesh volume against ∫ A(s) ds: the polygonal section is inscribed in the ellipse
    // (12-gon at 2 rings: area 0.955 of the ellipse), so a few percent below.
    const double volume = muscle_volume(m, k);
    double integral = 0.0;
    const int n = 2000;
    for (int q = 0; q < n; ++q) integral += tube.section((q + 0.5) * tube.length() / n).area() * tube.length() / n;
    EXPECT_LT(volume, integral) << g.muscles[k].name;
    EXPECT_GT(volume, 0.90 * integral) << g.muscles[k].name;
  }
  // Triceps: the distal tendon stays outside the 16 mm wrap cylinder about the hinge axis.
  const std::size_t tr = 4;
  ASSERT_EQ(m.muscles[tr].name, "triceps");
  double closest = 1e9;
  for (int e : muscle_tets(m, tr, "tendon_distal"))
    for (int i : m.mesh.tets[e]) {
      const Eigen::Vector3d d = m.mesh.nodes.col(i) - m.hinge_point;
      closest = std::min(closest, (d - d.dot(m.hinge_axis) * m.hinge_axis).norm());
    }
  EXPECT_GE(closest, g.triceps_wrap_radius);
  EXPECT_LT(closest, g.triceps_wrap_radius + 2.0);   // and it lies on it (wraps, not floats)
}

TEST(ArmGeometry, ExactAreaSectionsHaveTheEllipsesArea) {
  // A straight tube of constant elliptic section 10 x 6 mm: its mesh volume is the section
  // polygon's area times the length. The unit-disc polygon is the regular 6·rings-gon inscribed
  // in the unit circle, area 3 rings sin(π / (3 rings)) (3 at 2 rings); exact_area scales it to π.
  arm::TubeSpec spec;
  spec.name = "straight";
  spec.control = {{0, 0, 0}, {0, -80, 0}};
  spec.belly = spec.tendon_proximal = spec.tendon_distal = {10.0, 6.0};
  spec.region_fraction = {0.1, 0.1, 0.6, 0.1, 0.1};
  const arm::Tube tube(spec);
  const double ellipse = kPi * 10.0 * 6.0 * 80.0;
  for (int rings : {2, 3}) {
    double plain = 0.0, exact = 0.0;
    const fe::Mesh a = arm::mesh_tube(tube, {rings, 12});
    for (const auto& t : a.tets) plain += fe::tet_volume(a.nodes, t);
    const fe::Mesh b = arm::mesh_tube(tube, {rings, 12, true});
    for (const auto& t : b.tets) exact += fe::tet_volume(b.nodes, t);
    const double polygon = 3.0 * rings * std::sin(kPi / (3.0 * rings));
    EXPECT_NEAR(plain / ellipse, polygon / kPi, 1e-9) << rings << " rings";
    EXPECT_NEAR(exact / ellipse, 1.0, 1e-9) << rings << " rings";
  }
  // The coarse arm: each belly's volume over its arc length is its section's area (PCSA) with
  // exact sections, to within the chords of the curved centreline (the anconeus, short and bent,
  // 1.5 % short; the others within 0.2 %), and the scale is the polygon's alone (up to the
  // bend: the section planes fan, so volume is not exactly quadratic in the scale).
  const auto g = arm::ArmGeometry::standard();
  arm::ArmOptions options;
  options.exact_sections = true;
  const arm::ArmModel exact = arm::build_arm(options);
  const auto& plain = coarse();
  for (std::size_t k = 0; k < g.muscles.size(); ++k) {
    const arm::Tube muscle(g.muscles[k]);
    const auto& cuts = muscle.cuts();
    const double belly = muscle.section(0.5 * (cuts[2] + cuts[3])).area() * (cuts[3] - cuts[2]);
    const double plain_volume = muscle_volume(plain, k, "belly"), exact_volume = muscle_volume(exact, k, "belly");
    std::printf("%s: belly volume / (section area x length) %.4f plain, %.4f exact\n", g.muscles[k].name.c_str(),
                plain_volume / belly, exact_volume / belly);
    EXPECT_NEAR(exact_volume / belly, 1.0, 0.02) << g.muscles[k].name;
    const int rings = arm::tube_resolution(g.muscles[k].name, arm::MeshLevel::coarse).rings;
    EXPECT_NEAR(exact_volume / plain_volume, kPi / (3.0 * rings * std::sin(kPi / (3.0 * rings))), 1e-6)
        << g.muscles[k].name;
  }
}

TEST(ArmGeometry, InsertionTendonsPullOnTheRightSideOfTheHinge) {
  // Flexors' distal tendons pass anterior of the hinge (positive flexion moment arm of a pull
  // along the tendon towards the origin), extensors' posterior. Moment arm r = ((x − c) × f̂)·axis.
  const auto g = arm::ArmGeometry::standard();
  for (const auto& spec : g.muscles) {
    const arm::Tube tube(spec);
    const double L = tube.length();
    const Eigen::Vector3d x = tube.centre(L), pull = -tube.frame(L).col(0);
    const double arm_mm = (x - g.hinge_point).cross(pull).dot(g.hinge_axis);
    if (spec.role == arm::MuscleRole::flexor) EXPECT_GT(arm_mm, 10.0) << spec.name;
    else EXPECT_LT(arm_mm, -5.0) << spec.name;
    EXPECT_LT(std::abs(arm_mm), 60.0) << spec.name;
  }
}

TEST(ArmGeometry, FibresAreUnitAndFollowTheCentrelineInTheBelly) {
  const auto& m = coarse();
  const auto g = arm::ArmGeometry::standard();
  ASSERT_EQ(m.tet_fibre.size(), m.mesh.tets.size());
  for (const auto& f : m.tet_fibre) EXPECT_NEAR(f.norm(), 1.0, 1e-12);
  for (std::size_t k = 0; k < 5; ++k) {
    const arm::Tube tube(g.muscles[k]);
    // Near the centreline the harmonic field runs along it; towards the surface, at the belly's
    // ends, it fans out with the transition zones' flare (the Laplace field is tangent to the
    // lateral surface; the brachialis' semi-axes grow 2.4-3.7x within 10 mm there), so allow more
    // there.
    double sum_inner = 0.0, worst_inner = 0.0, sum = 0.0, worst = 0.0;
    int inner = 0, count = 0;
    for (int e : muscle_tets(m, k, "belly")) {
      double s = 0.0;
      const double rho = tube.normalised_radius(centroid(m.mesh, e), &s);
      const double a = angle_deg(m.tet_fibre[e], tube.frame(s).col(0));
      sum += a;
      worst = std::max(worst, a);
      ++count;
      if (rho < 0.5) {
        sum_inner += a;
        worst_inner = std::max(worst_inner, a);
        ++inner;
      }
    }
    ASSERT_GT(inner, 0);
    // Coarse (2-3 rings) values: inner mean 1.4-5.2°, max 7-20°; belly mean 1.5-7.4°, max 12-36°.
    std::printf("%-16s inner mean %.1f° max %.1f°, belly mean %.1f° max %.1f°\n", m.muscles[k].name.c_str(),
                sum_inner / inner, worst_inner, sum / count, worst);
    EXPECT_LT(sum_inner / inner, 6.0) << m.muscles[k].name;
    EXPECT_LT(worst_inner, 20.0) << m.muscles[k].name;
    EXPECT_LT(sum / count, 10.0) << m.muscles[k].name;
    EXPECT_LT(worst, 40.0) << m.muscles[k].name;
  }
}

TEST(ArmGeometry, DeterministicAndLevelsScale) {
  const auto again = arm::build_arm({arm::MeshLevel::coarse});
  const auto& m = coarse();
  EXPECT_EQ(again.mesh.tets, m.mesh.tets);
  EXPECT_EQ((again.mesh.nodes - m.mesh.nodes).cwiseAbs().maxCoeff(), 0.0);
  for (std::size_t e = 0; e < m.tet_fibre.size(); ++e) EXPECT_EQ(again.tet_fibre[e], m.tet_fibre[e]);
  const auto medium = arm::build_arm({arm::MeshLevel::medium});
  fe::check_mesh(medium.mesh);
  EXPECT_GE(medium.mesh.num_tets(), 45000);
  EXPECT_LE(medium.mesh.num_tets(), 75000);
  EXPECT_EQ(arm::parse_mesh_level("fine"), arm::MeshLevel::fine);
  EXPECT_EQ(arm::to_string(arm::MeshLevel::medium), "medium");
  try {
    arm::parse_mesh_level("huge");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("coarse|medium|fine"), std::string::npos);
  }
}

// ---------------------------------------------------------------- files and read_arm

TEST(ArmFiles, WritesFilesThatParseAndRoundTripThroughGmsh) {
  const auto& m = coarse();
  const fs::path dir = temp_dir("files");
  arm::write_arm_files(m, dir);
  for (const char* f : {"arm_muscles.vtu", "arm_bones.vtp", "arm.msh", "tet_counts.txt", "tet_counts.json", "arm_model.json"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  const auto model_file = nlohmann::json::parse(read_text(dir / "arm_model.json"));
  EXPECT_EQ(model_file["forearm_nodes"].get<std::vector<int>>(), m.mesh.node_set("forearm"));
  EXPECT_EQ(model_file["bones"].size(), m.humerus.size() + m.forearm.size());
  EXPECT_DOUBLE_EQ(model_file["hinge_axis"][2].get<double>(), m.hinge_axis.z());
  // JSON table: per-muscle counts add up to the mesh.
  const auto j = nlohmann::json::parse(read_text(dir / "tet_counts.json"));
  ASSERT_EQ(j["muscles"].size(), 5u);
  int total = 0;
  for (const auto& row : j["muscles"]) {
    EXPECT_EQ(row["tendon"].get<int>() + row["transition"].get<int>() + row["belly"].get<int>(), row["tets"].get<int>());
    total += row["tets"].get<int>();
  }
  EXPECT_EQ(total, m.mesh.num_tets());
  EXPECT_EQ(j["total_tets"].get<int>(), m.mesh.num_tets());
  const std::string table = read_text(dir / "tet_counts.txt");
  EXPECT_EQ(table, arm::tet_count_table(m));
  for (const auto& mu : m.muscles) EXPECT_NE(table.find(mu.name), std::string::npos);
  std::istringstream lines(table);
  std::string line, last;
  while (std::getline(lines, line)) last = line;
  EXPECT_EQ(last.rfind("total", 0), 0u);
  std::istringstream tot(last.substr(5));
  int tets = 0;
  tot >> tets;
  EXPECT_EQ(tets, m.mesh.num_tets());
  // VTU: the header counts and the arrays.
  const std::string vtu = read_text(dir / "arm_muscles.vtu");
  EXPECT_NE(vtu.find("NumberOfCells=\"" + std::to_string(m.mesh.num_tets()) + "\""), std::string::npos);
  EXPECT_NE(vtu.find("NumberOfPoints=\"" + std::to_string(m.mesh.num_nodes()) + "\""), std::string::npos);
  for (const char* name : {"\"region\"", "\"part\"", "\"muscle\"", "\"fibre\""}) EXPECT_NE(vtu.find(name), std::string::npos) << name;

  // Gmsh round trip: same nodes, tets, regions, node sets, and the fibres recomputed equal.
  const auto back = arm::read_arm(dir / "arm.msh");
  EXPECT_EQ(back.mesh.num_nodes(), m.mesh.num_nodes());
  EXPECT_EQ((back.mesh.nodes - m.mesh.nodes).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(back.mesh.tets, m.mesh.tets);
  EXPECT_EQ(back.mesh.region_names, m.mesh.region_names);
  EXPECT_EQ(back.mesh.tet_region, m.mesh.tet_region);
  EXPECT_EQ(back.mesh.node_sets, m.mesh.node_sets);
  for (const auto& [name, faces] : m.mesh.face_sets) {
    auto sorted = [](std::vector<std::array<int, 3>> v) {
      for (auto& f : v) std::sort(f.begin(), f.end());
      std::sort(v.begin(), v.end());
      return v;
    };
    ASSERT_TRUE(back.mesh.face_sets.count(name)) << name;
    EXPECT_EQ(sorted(back.mesh.face_sets.at(name)), sorted(faces)) << name;
  }
  for (std::size_t e = 0; e < m.tet_fibre.size(); ++e) ASSERT_NEAR((back.tet_fibre[e] - m.tet_fibre[e]).norm(), 0.0, 1e-9);
  EXPECT_EQ(back.hinge_axis, m.hinge_axis);
  fs::remove_all(dir);
}

TEST(ArmFiles, ReadArmNamesTheFirstMissingGroup) {
  const auto& m = coarse();
  const fs::path dir = temp_dir("missing");
  const std::string text = arm::gmsh_text(m.mesh);
  // Drop one physical name: the group is then anonymous in the file ("physical_<dim>_<tag>").
  auto without = [&](const std::string& group) {
    std::string t = text;
    const auto at = t.find(" \"" + group + "\"\n");
    EXPECT_NE(at, std::string::npos) << group;
    const auto begin = t.rfind('\n', at) + 1;
    t.erase(begin, t.find('\n', at) + 1 - begin);
    const auto count_at = t.find("$PhysicalNames\n") + 15;
    const auto count_end = t.find('\n', count_at);
    const int count = std::stoi(t.substr(count_at, count_end - count_at));
    t.replace(count_at, count_end - count_at, std::to_string(count - 1));
    return t;
  };
  for (const std::string group : {"biceps.insertion", "brachialis.belly", "triceps.origin"}) {
    const fs::path p = dir / "user.msh";
    std::ofstream(p) << without(group);
    try {
      arm::read_arm(p);
      FAIL() << "expected an error for " << group;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("'" + group + "'"), std::string::npos) << what;
      EXPECT_NE(what.find("user.msh"), std::string::npos) << what;
    }
  }
  fs::remove_all(dir);
}

TEST(ArmFiles, CapsuleSurfaceIsClosedWithTheCapsuleVolume) {
  const arm::Capsule c{"test", {1, 2, 3}, {4, -30, 8}, 6.0};
  const auto s = arm::capsule_surface(c, 48, 16);
  // Closed: every edge in exactly two triangles, with opposite orientations.
  std::map<std::pair<int, int>, int> edges;
  for (const auto& t : s.triangles)
    for (int k = 0; k < 3; ++k) ++edges[{t[k], t[(k + 1) % 3]}];
  for (const auto& [e, n] : edges) {
    EXPECT_EQ(n, 1);
    EXPECT_EQ(edges.count({e.second, e.first}), 1u);
  }
  // Divergence theorem: V = Σ (a · (b × c)) / 6 against π r² L + 4/3 π r³ (inscribed, slightly less).
  double v = 0.0;
  for (const auto& t : s.triangles) v += s.points[t[0]].dot(s.points[t[1]].cross(s.points[t[2]])) / 6.0;
  const double L = (c.b - c.a).norm(), exact = kPi * 36.0 * L + 4.0 / 3.0 * kPi * 216.0;
  EXPECT_LT(v, exact);
  EXPECT_GT(v, 0.98 * exact);
  // All points on the surface.
  for (const auto& p : s.points) EXPECT_NEAR(arm::capsule_distance(c, p), 0.0, 1e-9);
}

TEST(ArmFiles, BonesVtpTurnsTheForearm) {
  const auto& m = coarse();
  const fs::path dir = temp_dir("bones");
  arm::write_bones_vtp(dir / "b.vtp", m, 0.3);
  const std::string t = read_text(dir / "b.vtp");
  std::size_t tris = 0;
  for (const auto& c : m.humerus) tris += arm::capsule_surface(c).triangles.size();
  for (const auto& c : m.forearm) tris += arm::capsule_surface(c).triangles.size();
  EXPECT_NE(t.find("NumberOfPolys=\"" + std::to_string(tris) + "\""), std::string::npos);
  EXPECT_NE(t.find("Name=\"bone\""), std::string::npos);
  fs::remove_all(dir);
}
