// Tet4 meshes: generators (exact volumes, conformity by face counting and the Euler
// characteristic of a ball), mesh checks, and the Gmsh 4.1 reader on hand-written files.
#include "fe_backend/fe/mesh.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <sstream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <unistd.h>

namespace fe = prestretch::fe;
using Eigen::Vector3d;

namespace {

// Faces (sorted node triples) -> number of tets using them.
std::map<std::array<int, 3>, int> face_use(const fe::Mesh& m) {
  std::map<std::array<int, 3>, int> use;
  for (const auto& t : m.tets)
    for (int skip = 0; skip < 4; ++skip) {
      std::array<int, 3> f{};
      int k = 0;
      for (int a = 0; a < 4; ++a)
        if (a != skip) f[k++] = t[a];
      std::sort(f.begin(), f.end());
      ++use[f];
    }
  return use;
}

// V − E + F − T; 1 for a triangulated ball (a conforming mesh of a contractible solid).
long euler_characteristic(const fe::Mesh& m) {
  std::set<std::pair<int, int>> edges;
  for (const auto& t : m.tets)
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) edges.insert({std::min(t[a], t[b]), std::max(t[a], t[b])});
  return static_cast<long>(m.num_nodes()) - static_cast<long>(edges.size()) +
         static_cast<long>(face_use(m).size()) - static_cast<long>(m.tets.size());
}

double total_volume(const fe::Mesh& m) {
  double v = 0.0;
  for (const auto& t : m.tets) v += fe::tet_volume(m.nodes, t);
  return v;
}

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    path = std::filesystem::temp_directory_path() / ("prestretch_mesh_" + std::to_string(::getpid()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::filesystem::path write(const std::string& name, const std::string& text) const {
    const auto p = path / name;
    std::ofstream(p) << text;
    return p;
  }
};

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(FeMesh, TetVolumeOfTheUnitCornerTet) {
  Eigen::Matrix3Xd x(3, 4);
  x << 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_DOUBLE_EQ(fe::tet_volume(x, {0, 1, 2, 3}), 1.0 / 6.0);
  EXPECT_DOUBLE_EQ(fe::tet_volume(x, {0, 2, 1, 3}), -1.0 / 6.0);
}

TEST(FeMesh, BoxMeshIsConformingPositiveAndExact) {
  const Vector3d lo(-1.0, 2.0, 0.5), hi(3.0, 3.5, 4.5);
  const fe::Mesh m = fe::box_mesh(lo, hi, 4, 3, 5);
  EXPECT_EQ(m.num_tets(), 6 * 4 * 3 * 5);
  EXPECT_EQ(m.num_nodes(), 5 * 4 * 6);
  EXPECT_NO_THROW(fe::check_mesh(m));
  for (const auto& t : m.tets) EXPECT_GT(fe::tet_volume(m.nodes, t), 0.0);
  EXPECT_NEAR(total_volume(m), 4.0 * 1.5 * 4.0, 1e-12);
  // Conformity: interior faces are shared by exactly two tets, boundary faces by one and lie on
  // the box surface; 2 triangles per boundary quad.
  int boundary = 0;
  for (const auto& [f, n] : face_use(m)) {
    ASSERT_LE(n, 2);
    if (n == 1) {
      ++boundary;
      const Vector3d c = (m.nodes.col(f[0]) + m.nodes.col(f[1]) + m.nodes.col(f[2])) / 3.0;
      const bool on_surface = (c - lo).cwiseAbs().minCoeff() < 1e-12 || (c - hi).cwiseAbs().minCoeff() < 1e-12;
      EXPECT_TRUE(on_surface) << c.transpose();
    }
  }
  EXPECT_EQ(boundary, 2 * 2 * (4 * 3 + 3 * 5 + 4 * 5));
  EXPECT_EQ(euler_characteristic(m), 1);
  // Node and face sets: counts, areas, outward normals.
  EXPECT_EQ(m.node_set("xmin").size(), 4u * 6u);
  EXPECT_EQ(m.node_set("zmax").size(), 5u * 4u);
  const std::map<std::string, std::pair<Vector3d, double>> expect{
      {"xmin", {-Vector3d::UnitX(), 1.5 * 4.0}}, {"xmax", {Vector3d::UnitX(), 1.5 * 4.0}},
      {"ymin", {-Vector3d::UnitY(), 4.0 * 4.0}}, {"ymax", {Vector3d::UnitY(), 4.0 * 4.0}},
      {"zmin", {-Vector3d::UnitZ(), 4.0 * 1.5}}, {"zmax", {Vector3d::UnitZ(), 4.0 * 1.5}}};
  for (const auto& [name, normal_area] : expect) {
    Vector3d area_vector = Vector3d::Zero();
    for (const auto& f : m.face_sets.at(name)) {
      area_vector += 0.5 * (m.nodes.col(f[1]) - m.nodes.col(f[0])).cross(m.nodes.col(f[2]) - m.nodes.col(f[0]));
      for (int i : f) EXPECT_TRUE(std::binary_search(m.node_set(name).begin(), m.node_set(name).end(), i));
    }
    EXPECT_LE((area_vector - normal_area.second * normal_area.first).norm(), 1e-12) << name;
  }
  EXPECT_EQ(m.region("solid"), 0);
}

TEST(FeMesh, SpindleHasRegionsSetsAndScales) {
  fe::SpindleOptions o;
  const fe::Mesh m = fe::spindle_mesh(o);
  EXPECT_GT(m.num_tets(), 4000);
  EXPECT_LT(m.num_tets(), 6500);
  EXPECT_NO_THROW(fe::check_mesh(m));
  EXPECT_EQ(euler_characteristic(m), 1);
  for (const auto& [f, n] : face_use(m)) ASSERT_LE(n, 2);
  // Regions by axial position of the tet centroids.
  const double L = o.length, z1 = o.tendon_fraction * L, z2 = z1 + o.transition_fraction * L;
  const double bounds[6] = {0, z1, z2, L - z2, L - z1, L};
  const char* names[5] = {"tendon_proximal", "transition_proximal", "belly", "transition_distal", "tendon_distal"};
  std::vector<double> region_volume(5, 0.0);
  for (int e = 0; e < m.num_tets(); ++e) {
    const auto& t = m.tets[e];
    const double zc = (m.nodes(2, t[0]) + m.nodes(2, t[1]) + m.nodes(2, t[2]) + m.nodes(2, t[3])) / 4.0;
    const int r = m.tet_region[e];
    ASSERT_GE(r, 0);
    ASSERT_LT(r, 5);
    EXPECT_GT(zc, bounds[r]);
    EXPECT_LT(zc, bounds[r + 1]);
    region_volume[r] += fe::tet_volume(m.nodes, t);
  }
  for (int r = 0; r < 5; ++r) EXPECT_EQ(m.region(names[r]), r);
  // Tendons are cylinders of radius 3 inscribed by a 6M-gon (M = 3 rings at refinement 1).
  const int sides = 18;
  const double polygon = 0.5 * sides * std::sin(2 * M_PI / sides) * o.tendon_radius * o.tendon_radius;
  EXPECT_NEAR(region_volume[0], polygon * z1, 1e-9);
  EXPECT_NEAR(region_volume[4], polygon * z1, 1e-9);
  // Belly: volume of revolution π ∫ r² dz times the polygon factor, within the axial linearization.
  double revolution = 0.0;
  const int n = 20000;
  for (int q = 0; q < n; ++q) {
    const double z = z1 + (q + 0.5) * (L - 2 * z1) / n;
    const double s = (z - z1) / (L - 2 * z1);
    const double r = o.tendon_radius + (o.belly_radius - o.tendon_radius) * std::pow(std::sin(M_PI * s), 2);
    revolution += r * r * (L - 2 * z1) / n;
  }
  const double factor = polygon / (o.tendon_radius * o.tendon_radius);
  const double belly_volume = region_volume[1] + region_volume[2] + region_volume[3];
  EXPECT_NEAR(belly_volume / (factor * revolution), 1.0, 0.02);
  // Exactly: between two layers the prisms tile a frustum of the 18-gon pyramid (planar lateral
  // trapezoids), volume h/3 (A0 + sqrt(A0 A1) + A1).
  std::map<double, double> layer_radius;   // z -> outer radius
  for (int i = 0; i < m.num_nodes(); ++i) {
    double& r = layer_radius[m.nodes(2, i)];
    r = std::max(r, m.nodes.col(i).head<2>().norm());
  }
  double frustums = 0.0;
  for (auto it = layer_radius.begin(); std::next(it) != layer_radius.end(); ++it) {
    const auto next = std::next(it);
    const double h = next->first - it->first, r0 = it->second, r1 = next->second;
    frustums += h * factor * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0;
  }
  EXPECT_NEAR(total_volume(m), frustums, 1e-9 * frustums);
  // End node sets.
  for (int i : m.node_set("origin")) EXPECT_EQ(m.nodes(2, i), 0.0);
  for (int i : m.node_set("insertion")) EXPECT_EQ(m.nodes(2, i), L);
  EXPECT_EQ(m.node_set("origin").size(), 1u + 6u * (1u + 2u + 3u));   // centre + 3 rings of 6m
  EXPECT_EQ(m.face_sets.at("origin").size(), 6u * 9u);   // 6 M² triangles
  EXPECT_EQ(m.face_sets.at("insertion").size(), 6u * 9u);
  // Refinement 2 has about 8 times the tets.
  o.refinement = 2.0;
  const fe::Mesh m2 = fe::spindle_mesh(o);
  EXPECT_NO_THROW(fe::check_mesh(m2));
  EXPECT_GT(m2.num_tets(), 6 * m.num_tets());
  EXPECT_LT(m2.num_tets(), 10 * m.num_tets());
}

// The kept-belly profile: the belly is a prism of the belly section from one transition zone to
// the other, and each transition zone rises from the tendon radius to it by 3t² − 2t³.
TEST(FeMesh, KeptBellySpindleKeepsTheBellySectionBetweenTheTransitionZones) {
  fe::SpindleOptions o;
  o.profile = fe::SpindleProfile::kept_belly;
  const double L = o.length, z1 = o.tendon_fraction * L, z2 = z1 + o.transition_fraction * L;
  EXPECT_DOUBLE_EQ(fe::spindle_radius(o, 0.5 * z1), o.tendon_radius);
  EXPECT_NEAR(fe::spindle_radius(o, z1 + 1e-12), o.tendon_radius, 1e-9);
  EXPECT_DOUBLE_EQ(fe::spindle_radius(o, 0.5 * (z1 + z2)), 0.5 * (o.tendon_radius + o.belly_radius));
  EXPECT_DOUBLE_EQ(fe::spindle_radius(o, z1 + 0.25 * (z2 - z1)),
                   o.tendon_radius + (o.belly_radius - o.tendon_radius) * 0.15625);   // 3/16 − 2/64
  EXPECT_NEAR(fe::spindle_radius(o, z2 - 1e-12), o.belly_radius, 1e-9);
  EXPECT_DOUBLE_EQ(fe::spindle_radius(o, 0.5 * L), o.belly_radius);
  EXPECT_DOUBLE_EQ(fe::spindle_radius(o, L - z1 - 0.25 * (z2 - z1)), fe::spindle_radius(o, z1 + 0.25 * (z2 - z1)));
  fe::SpindleOptions fusiform = o;
  fusiform.profile = fe::SpindleProfile::fusiform;
  EXPECT_LT(fe::spindle_radius(fusiform, z2), 0.5 * o.belly_radius);   // the narrow belly end it replaces

  const fe::Mesh m = fe::spindle_mesh(o);
  EXPECT_NO_THROW(fe::check_mesh(m));
  EXPECT_EQ(euler_characteristic(m), 1);
  for (const auto& [f, n] : face_use(m)) ASSERT_LE(n, 2);
  const int sides = 18;   // 6M-gon, M = 3 rings at refinement 1
  const double factor = 0.5 * sides * std::sin(2 * M_PI / sides);
  std::vector<double> region_volume(5, 0.0);
  for (int e = 0; e < m.num_tets(); ++e) region_volume[m.tet_region[e]] += fe::tet_volume(m.nodes, m.tets[e]);
  const double belly_length = L - 2 * z2;
  EXPECT_NEAR(region_volume[2], factor * o.belly_radius * o.belly_radius * belly_length, 1e-9 * region_volume[2]);
  EXPECT_NEAR(region_volume[0], factor * o.tendon_radius * o.tendon_radius * z1, 1e-9);
  EXPECT_NEAR(region_volume[3], region_volume[1], 1e-9 * region_volume[1]);
  // Each layer's outer ring lies on the profile; the flares are split into layers.
  std::map<double, double> layer_radius;   // z -> outer radius
  for (int i = 0; i < m.num_nodes(); ++i) {
    double& r = layer_radius[m.nodes(2, i)];
    r = std::max(r, m.nodes.col(i).head<2>().norm());
  }
  int inside_transition = 0;
  for (const auto& [z, r] : layer_radius) {
    EXPECT_NEAR(r, fe::spindle_radius(o, z), 1e-12) << "z = " << z;
    if (z > z1 && z < z2) ++inside_transition;
  }
  EXPECT_GE(inside_transition, 1);   // two layers or more across each flare at refinement 1
  EXPECT_GT(region_volume[1], factor * o.tendon_radius * o.tendon_radius * (z2 - z1));
  EXPECT_LT(region_volume[1], factor * o.belly_radius * o.belly_radius * (z2 - z1));
  EXPECT_EQ(fe::parse_spindle_profile("kept-belly"), fe::SpindleProfile::kept_belly);
  EXPECT_EQ(fe::parse_spindle_profile("fusiform"), fe::SpindleProfile::fusiform);
  EXPECT_FALSE(fe::parse_spindle_profile("round"));
  EXPECT_STREQ(fe::to_string(fe::SpindleProfile::kept_belly), "kept-belly");
}

// Volume patches (the groups of patch averaging): a partition of the tets into face-connected
// pieces of one region each, numbered by their lowest tet, between half and about one and a
// half times the target size, the same on every call. The generator meshes number their tets
// hexahedron by hexahedron (prism pair by prism pair), so their patches come out whole; a
// shuffled tet order gives irregular patches and leftovers to merge, as an unstructured mesh
// would.
TEST(FeMesh, VolumePatchesPartitionIntoFaceConnectedPiecesOfOneRegion) {
  const fe::Mesh box = fe::box_mesh(Vector3d::Zero(), Vector3d(6, 4, 5), 6, 4, 5);
  const fe::Mesh spindle = fe::spindle_mesh(fe::SpindleOptions{});
  fe::Mesh shuffled = spindle;
  {
    std::vector<int> order(spindle.num_tets());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    std::mt19937 rng(5);
    std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t i = 0; i < order.size(); ++i) {
      shuffled.tets[i] = spindle.tets[order[i]];
      shuffled.tet_region[i] = spindle.tet_region[order[i]];
    }
  }
  for (const fe::Mesh* m : {&box, &spindle, static_cast<const fe::Mesh*>(&shuffled)}) {
    const std::vector<int> patch = fe::volume_patches(*m);
    ASSERT_EQ(patch.size(), m->tets.size());
    EXPECT_EQ(patch, fe::volume_patches(*m));
    const int count = *std::max_element(patch.begin(), patch.end()) + 1;
    std::vector<std::vector<int>> members(count);
    int next = 0;
    for (int e = 0; e < m->num_tets(); ++e) {
      ASSERT_GE(patch[e], 0);
      ASSERT_LE(patch[e], next) << "patch numbers in the order of their lowest tet";
      if (patch[e] == next) ++next;
      members[patch[e]].push_back(e);
    }
    // Tets sharing a face (by counting node triples), within each patch.
    std::map<std::array<int, 3>, std::vector<int>> faces;
    for (int e = 0; e < m->num_tets(); ++e)
      for (int skip = 0; skip < 4; ++skip) {
        std::array<int, 3> f{};
        for (int a = 0, k = 0; a < 4; ++a)
          if (a != skip) f[k++] = m->tets[e][a];
        std::sort(f.begin(), f.end());
        faces[f].push_back(e);
      }
    std::map<int, std::vector<int>> adjacent;
    for (const auto& [f, tets] : faces)
      if (tets.size() == 2 && patch[tets[0]] == patch[tets[1]]) {
        adjacent[tets[0]].push_back(tets[1]);
        adjacent[tets[1]].push_back(tets[0]);
      }
    int smallest = 1 << 30, largest = 0;
    for (const auto& tets : members) {
      ASSERT_FALSE(tets.empty());
      smallest = std::min<int>(smallest, tets.size());
      largest = std::max<int>(largest, tets.size());
      std::set<int> reached{tets[0]};
      std::vector<int> todo{tets[0]};
      while (!todo.empty()) {
        const int e = todo.back();
        todo.pop_back();
        EXPECT_EQ(m->tet_region[e], m->tet_region[tets[0]]);
        for (int u : adjacent[e])
          if (reached.insert(u).second) todo.push_back(u);
      }
      EXPECT_EQ(reached.size(), tets.size()) << "a patch that is not face-connected";
    }
    EXPECT_GE(smallest, 3);
    EXPECT_LE(largest, 9);
    if (m != &shuffled) EXPECT_EQ(smallest, 6);
    if (m != &shuffled) EXPECT_EQ(largest, 6);
    // About one patch per six tets: as many volume constraints as nodes, like nodal averaging.
    EXPECT_NEAR(double(m->num_tets()) / count, 6.0, 1.0);
  }
  EXPECT_THROW(fe::volume_patches(box, 0), std::invalid_argument);
}

TEST(FeMesh, CheckMeshNamesTheBadElement) {
  fe::Mesh m = fe::box_mesh(Vector3d::Zero(), Vector3d::Ones(), 2, 2, 2);
  fe::Mesh inverted = m;
  std::swap(inverted.tets[7][1], inverted.tets[7][2]);
  EXPECT_NE(error_of([&] { fe::check_mesh(inverted); }).find("tet 7 is inverted"), std::string::npos);
  fe::Mesh flat = m;
  flat.nodes.col(flat.tets[3][3]) = flat.nodes.col(flat.tets[3][0]) + 0.5 * (flat.nodes.col(flat.tets[3][1]) - flat.nodes.col(flat.tets[3][0])) +
                                     0.5 * (flat.nodes.col(flat.tets[3][2]) - flat.nodes.col(flat.tets[3][0]));
  EXPECT_NE(error_of([&] { fe::check_mesh(flat); }).find("is degenerate"), std::string::npos);
  fe::Mesh bad_index = m;
  bad_index.tets[5][2] = 999;
  EXPECT_NE(error_of([&] { fe::check_mesh(bad_index); }).find("tet 5 has node index 999"), std::string::npos);
  fe::Mesh bad_region = m;
  bad_region.tet_region[2] = 3;
  EXPECT_NE(error_of([&] { fe::check_mesh(bad_region); }).find("tet 2 has region index 3"), std::string::npos);
  fe::Mesh bad_set = m;
  bad_set.node_sets["xmin"].push_back(-1);
  EXPECT_NE(error_of([&] { fe::check_mesh(bad_set); }).find("node set 'xmin'"), std::string::npos);
  const std::string unknown = error_of([&] { m.node_set("top"); });
  EXPECT_NE(unknown.find("'top'"), std::string::npos);
  EXPECT_NE(unknown.find("'xmax'"), std::string::npos) << unknown;
  const std::string region = error_of([&] { m.region("belly"); });
  EXPECT_NE(region.find("'belly'"), std::string::npos);
  EXPECT_NE(region.find("'solid'"), std::string::npos);
}

namespace {

// Two tets sharing the face (1, 2, 3) of a triangular bipyramid, in two physical volumes; the
// second tet is written with negative orientation; node 99 is on no tet; tags are not contiguous.
const char* kTwoTets = R"($MeshFormat
4.1 0 8
$EndMeshFormat
$PhysicalNames
5
0 11 "tip"
1 12 "edge"
2 13 "base"
3 21 "muscle"
3 22 "tendon"
$EndPhysicalNames
$Entities
1 1 1 2
5 0 0 -1 1 11
7 0 0 0 1 0 0 1 12 2 1 -2
3 0 0 0 1 1 0 1 13 0
1 0 0 -1 1 1 1 1 21 0
2 0 0 0 1 1 1 1 22 0
$EndEntities
$Nodes
2 6 10 99
3 1 0 5
10
20
30
40
99
0 0 0
1 0 0
0 1 0
0 0 1
7 7 7
0 5 0 1
50
0.2 0.2 -1
$EndNodes
$Elements
5 5 1 5
3 1 4 1
1 10 20 30 40
3 2 4 1
2 10 20 30 50
2 3 2 1
3 10 20 30
1 7 1 1
4 10 20
0 5 15 1
5 50
$EndElements
)";

}  // namespace

TEST(FeMesh, ReadsAHandWrittenGmshFile) {
  TempDir dir;
  const fe::Mesh m = fe::read_gmsh(dir.write("two.msh", kTwoTets));
  EXPECT_EQ(m.num_nodes(), 5);   // node 99 dropped
  EXPECT_EQ(m.num_tets(), 2);
  EXPECT_EQ(m.region_names, (std::vector<std::string>{"muscle", "tendon"}));
  EXPECT_EQ(m.tet_region, (std::vector<int>{0, 1}));
  for (const auto& t : m.tets) EXPECT_NEAR(fe::tet_volume(m.nodes, t), 1.0 / 6.0, 1e-15);
  // Node indices follow the file order of the tags: 10->0, 20->1, 30->2, 40->3, 50->4.
  EXPECT_EQ(m.nodes.col(4), Vector3d(0.2, 0.2, -1));
  EXPECT_EQ(m.node_set("base"), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(m.node_set("edge"), (std::vector<int>{0, 1}));
  EXPECT_EQ(m.node_set("tip"), (std::vector<int>{4}));
  ASSERT_EQ(m.face_sets.at("base").size(), 1u);
  EXPECT_EQ(m.face_sets.at("base")[0], (std::array<int, 3>{0, 1, 2}));
  EXPECT_EQ(m.face_sets.count("edge"), 0u);
  EXPECT_NE(error_of([&] { m.node_set("insertion"); }).find("'base', 'edge', 'tip'"), std::string::npos);
}

TEST(FeMesh, MalformedGmshFilesNameFileAndLine) {
  TempDir dir;
  const std::string good = kTwoTets;
  auto replace_line = [&](int line, const std::string& text) {
    std::istringstream is(good);
    std::string out, l;
    for (int n = 1; std::getline(is, l); ++n) out += (n == line ? text : l) + "\n";
    return out;
  };
  auto truncate_at = [&](int lines) {
    std::istringstream is(good);
    std::string out, l;
    for (int n = 1; n <= lines && std::getline(is, l); ++n) out += l + "\n";
    return out;
  };
  struct Bad {
    std::string text, expect;
  };
  const std::vector<Bad> cases{
      {replace_line(2, "2.2 0 8"), "bad.msh:2: unsupported .msh version 2.2"},
      {replace_line(2, "4.1 1 8"), "bad.msh:2: binary"},
      {replace_line(28, "0 x 0"), "bad.msh:28: expected a number"},
      {replace_line(40, "1 10 20 30"), "bad.msh:40: element of type 4 needs 4 nodes, got 3"},
      {replace_line(42, "2 10 20 30 77"), "bad.msh:42: element 2 uses undefined node 77"},
      {replace_line(41, "3 2 11 1"), "bad.msh:41: 10-node tetrahedra are not supported"},
      {replace_line(38, "5 4 1 5"), "bad.msh:38: $Elements header announces 4 elements"},
      {truncate_at(30), "bad.msh:30: unexpected end of file"},
      {replace_line(13, "1 1 1 two"), "bad.msh:13: expected an integer"},
      {"$Nodes\n", "bad.msh:1: expected $MeshFormat first"},
      // The two tets made coplanar: node 50 moved into the plane z = 0.
      {replace_line(35, "0.2 0.2 0"), "bad.msh:42: tet 1 is degenerate"},
  };
  for (const auto& c : cases) {
    const auto path = dir.write("bad.msh", c.text);
    const std::string what = error_of([&] { fe::read_gmsh(path); });
    EXPECT_NE(what.find(c.expect), std::string::npos) << "expected '" << c.expect << "', got '" << what << "'";
  }
  EXPECT_NE(error_of([&] { fe::read_gmsh(dir.path / "missing.msh"); }).find("missing.msh: cannot open"), std::string::npos);
  // Without $Entities the physical groups cannot be resolved.
  std::string no_entities = good;
  no_entities.erase(no_entities.find("$Entities"), no_entities.find("$Nodes") - no_entities.find("$Entities"));
  EXPECT_NE(error_of([&] { fe::read_gmsh(dir.write("bad.msh", no_entities)); }).find("$Entities section missing"),
            std::string::npos);
}
