// Tet4 meshes: checks, the Gmsh 4.1 ASCII reader and the box / spindle generators.
#include "fe_backend/fe/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

namespace prestretch::fe {
namespace {

std::string join_names(const std::vector<std::string>& names) {
  if (names.empty()) return "(none)";
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "'" : ", '") + n + "'";
  return out;
}

void sort_unique(std::vector<int>& v) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
}

// --- Gmsh reader --------------------------------------------------------------------------------

class MshLexer {
 public:
  explicit MshLexer(const std::filesystem::path& path) : path_(path.string()) {
    std::ifstream in(path);
    if (!in) throw std::invalid_argument(path_ + ": cannot open mesh file");
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      lines_.push_back(line);
    }
    if (in.bad()) throw std::invalid_argument(path_ + ": read error");
  }
  bool done() const { return next_ >= lines_.size(); }
  int line_number() const { return static_cast<int>(current_) + 1; }
  // The next line (advances); error at end of file naming what was expected.
  const std::string& line(const char* expected) {
    if (done())
      throw std::invalid_argument(path_ + ":" + std::to_string(lines_.size()) +
                                  ": unexpected end of file, expected " + expected);
    current_ = next_++;
    return lines_[current_];
  }
  [[noreturn]] void fail(const std::string& what) const { fail_at(line_number(), what); }
  [[noreturn]] void fail_at(int line, const std::string& what) const {
    throw std::invalid_argument(path_ + ":" + std::to_string(line) + ": " + what);
  }
  // Whitespace-separated tokens of the next line.
  std::vector<std::string> tokens(const char* expected) {
    std::istringstream is(line(expected));
    std::vector<std::string> out;
    std::string t;
    while (is >> t) out.push_back(t);
    return out;
  }
  long long to_int(const std::string& s, const char* what) const {
    std::size_t pos = 0;
    long long v = 0;
    try {
      v = std::stoll(s, &pos);
    } catch (const std::exception&) {
      fail(std::string("expected an integer ") + what + ", got '" + s + "'");
    }
    if (pos != s.size()) fail(std::string("expected an integer ") + what + ", got '" + s + "'");
    return v;
  }
  double to_double(const std::string& s, const char* what) const {
    std::size_t pos = 0;
    double v = 0;
    try {
      v = std::stod(s, &pos);
    } catch (const std::exception&) {
      fail(std::string("expected a number ") + what + ", got '" + s + "'");
    }
    if (pos != s.size() || !std::isfinite(v))
      fail(std::string("expected a finite number ") + what + ", got '" + s + "'");
    return v;
  }
  // Integer tokens of the next line, at least `min_count` of them.
  std::vector<long long> ints(const char* what, std::size_t min_count) {
    const auto t = tokens(what);
    if (t.size() < min_count)
      fail(std::string("expected ") + std::to_string(min_count) + " values (" + what + "), got " +
           std::to_string(t.size()));
    std::vector<long long> out;
    for (const auto& s : t) out.push_back(to_int(s, what));
    return out;
  }
  void expect_end(const std::string& section) {
    const auto t = tokens(("$End" + section).c_str());
    if (t.size() != 1 || t[0] != "$End" + section)
      fail("expected $End" + section + ", got '" + (t.empty() ? std::string() : t[0]) + "'");
  }

 private:
  std::string path_;
  std::vector<std::string> lines_;
  std::size_t next_ = 0, current_ = 0;
};

// Number of nodes of the Gmsh element types a volume mesh file typically contains.
int gmsh_nodes_per_element(int type) {
  switch (type) {
    case 1: return 2;    // line
    case 2: return 3;    // triangle
    case 3: return 4;    // quadrangle
    case 4: return 4;    // tetrahedron
    case 5: return 8;    // hexahedron
    case 6: return 6;    // prism
    case 7: return 5;    // pyramid
    case 8: return 3;    // 3-node line
    case 9: return 6;    // 6-node triangle
    case 11: return 10;  // 10-node tetrahedron
    case 15: return 1;   // point
    default: return -1;
  }
}

}  // namespace

std::vector<std::array<int, 3>> boundary_faces(const Eigen::Matrix3Xd& nodes,
                                               const std::vector<std::array<int, 4>>& tets) {
  static constexpr int kFace[4][4] = {{1, 2, 3, 0}, {0, 3, 2, 1}, {0, 1, 3, 2}, {0, 2, 1, 3}};
  // Every face of every tet under its sorted node triple; a triple that occurs once is on the
  // boundary. A sorted flat list (in the order of the triples, as a tree would give them) is
  // several times cheaper than counting in a tree; every contact search starts from this.
  struct FaceUse {
    std::array<int, 3> key;
    std::array<int, 4> nodes;   // the face's three nodes as the tet orders them, then the fourth
  };
  std::vector<FaceUse> uses;
  uses.reserve(4 * tets.size());
  for (const auto& t : tets)
    for (const auto& f : kFace) {
      FaceUse u{{t[f[0]], t[f[1]], t[f[2]]}, {t[f[0]], t[f[1]], t[f[2]], t[f[3]]}};
      std::sort(u.key.begin(), u.key.end());
      uses.push_back(u);
    }
  std::sort(uses.begin(), uses.end(), [](const FaceUse& a, const FaceUse& b) { return a.key < b.key; });
  std::vector<std::array<int, 3>> out;
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i + 1;
    while (j < uses.size() && uses[j].key == uses[i].key) ++j;
    if (j == i + 1) {
      const std::array<int, 4>& n = uses[i].nodes;
      std::array<int, 3> f{n[0], n[1], n[2]};
      const Eigen::Vector3d a = nodes.col(f[0]), b = nodes.col(f[1]), c = nodes.col(f[2]);
      if ((b - a).cross(c - a).dot(nodes.col(n[3]) - a) > 0.0) std::swap(f[1], f[2]);
      out.push_back(f);
    }
    i = j;
  }
  return out;
}


int Mesh::region(const std::string& name) const {
  for (std::size_t r = 0; r < region_names.size(); ++r)
    if (region_names[r] == name) return static_cast<int>(r);
  throw std::invalid_argument("unknown region '" + name + "'; the mesh has " +
                              join_names(region_names));
}

const std::vector<int>& Mesh::node_set(const std::string& name) const {
  const auto it = node_sets.find(name);
  if (it != node_sets.end()) return it->second;
  std::vector<std::string> names;
  for (const auto& [n, _] : node_sets) names.push_back(n);
  throw std::invalid_argument("unknown node set '" + name + "'; the mesh has " + join_names(names));
}

double tet_volume(const Eigen::Matrix3Xd& nodes, const std::array<int, 4>& t) {
  const Eigen::Vector3d x0 = nodes.col(t[0]);
  return (nodes.col(t[1]) - x0).dot((nodes.col(t[2]) - x0).cross(nodes.col(t[3]) - x0)) / 6.0;
}

void check_mesh(const Mesh& mesh) {
  const int n = mesh.num_nodes();
  if (!mesh.nodes.allFinite()) {
    for (int i = 0; i < n; ++i)
      if (!mesh.nodes.col(i).allFinite())
        throw std::invalid_argument("mesh node " + std::to_string(i) + " has a non-finite coordinate");
  }
  if (mesh.tets.empty()) throw std::invalid_argument("mesh has no tetrahedra");
  if (mesh.tet_region.size() != mesh.tets.size())
    throw std::invalid_argument("mesh has " + std::to_string(mesh.tets.size()) + " tets but " +
                                std::to_string(mesh.tet_region.size()) + " region indices");
  const int num_regions = static_cast<int>(mesh.region_names.size());
  for (std::size_t e = 0; e < mesh.tets.size(); ++e) {
    const auto& t = mesh.tets[e];
    for (int a = 0; a < 4; ++a) {
      if (t[a] < 0 || t[a] >= n)
        throw std::invalid_argument("tet " + std::to_string(e) + " has node index " +
                                    std::to_string(t[a]) + " outside [0, " + std::to_string(n) + ")");
      for (int b = 0; b < a; ++b)
        if (t[a] == t[b])
          throw std::invalid_argument("tet " + std::to_string(e) + " is degenerate: node " +
                                      std::to_string(t[a]) + " appears twice");
    }
    const int r = mesh.tet_region[e];
    if (r < 0 || r >= num_regions)
      throw std::invalid_argument("tet " + std::to_string(e) + " has region index " +
                                  std::to_string(r) + " but the mesh names " +
                                  std::to_string(num_regions) + " regions");
    // Degenerate relative to its own size: V / L³ of a regular tet is 0.118; 1e-10 is a flat tet.
    double L = 0.0;
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < a; ++b) L = std::max(L, (mesh.nodes.col(t[a]) - mesh.nodes.col(t[b])).norm());
    const double V = tet_volume(mesh.nodes, t);
    if (V < 0.0 && -V > 1e-10 * L * L * L)
      throw std::invalid_argument("tet " + std::to_string(e) + " is inverted (volume " +
                                  std::to_string(V) + " mm³)");
    if (!(V > 1e-10 * L * L * L))
      throw std::invalid_argument("tet " + std::to_string(e) + " is degenerate (volume " +
                                  std::to_string(V) + " mm³, longest edge " + std::to_string(L) + " mm)");
  }
  for (const auto& [name, set] : mesh.node_sets)
    for (int i : set)
      if (i < 0 || i >= n)
        throw std::invalid_argument("node set '" + name + "' has node index " + std::to_string(i) +
                                    " outside [0, " + std::to_string(n) + ")");
  for (const auto& [name, set] : mesh.face_sets)
    for (const auto& f : set)
      for (int i : f)
        if (i < 0 || i >= n)
          throw std::invalid_argument("face set '" + name + "' has node index " + std::to_string(i) +
                                      " outside [0, " + std::to_string(n) + ")");
}

Mesh read_gmsh(const std::filesystem::path& path) {
  MshLexer lex(path);
  std::map<std::pair<int, int>, std::string> physical_names;   // (dim, tag) -> name
  std::map<std::pair<int, int>, std::vector<int>> entity_physicals;   // (dim, entity) -> tags
  std::unordered_map<long long, Eigen::Vector3d> node_xyz;
  std::vector<long long> node_order;   // tags in file order
  struct RawElements {
    int dim, entity, type;
    std::vector<std::vector<long long>> nodes;
    std::vector<int> lines;
  };
  std::vector<RawElements> element_blocks;
  bool have_format = false, have_entities = false, have_nodes = false, have_elements = false;

  while (!lex.done()) {
    const auto head = lex.tokens("a section");
    if (head.empty()) continue;
    const std::string& s = head[0];
    if (s == "$MeshFormat") {
      const auto t = lex.tokens("version line");
      if (t.size() < 3) lex.fail("expected 'version file-type data-size'");
      if (t[0] != "4.1") lex.fail("unsupported .msh version " + t[0] + " (need 4.1; re-export with Mesh.MshFileVersion = 4.1)");
      if (t[1] != "0") lex.fail("binary .msh files are not supported (export with Mesh.Binary = 0)");
      lex.expect_end("MeshFormat");
      have_format = true;
    } else if (!have_format) {
      lex.fail("expected $MeshFormat first, got '" + s + "'");
    } else if (s == "$PhysicalNames") {
      const long long count = lex.ints("number of physical names", 1)[0];
      for (long long i = 0; i < count; ++i) {
        const std::string& l = lex.line("a physical name");
        std::istringstream is(l);
        int dim = 0, tag = 0;
        if (!(is >> dim >> tag)) lex.fail("expected 'dim tag \"name\"'");
        const auto q1 = l.find('"'), q2 = l.rfind('"');
        if (q1 == std::string::npos || q2 == q1) lex.fail("physical name must be quoted");
        physical_names[{dim, tag}] = l.substr(q1 + 1, q2 - q1 - 1);
      }
      lex.expect_end("PhysicalNames");
    } else if (s == "$Entities") {
      const auto counts = lex.ints("numPoints numCurves numSurfaces numVolumes", 4);
      for (int dim = 0; dim < 4; ++dim)
        for (long long i = 0; i < counts[dim]; ++i) {
          const auto t = lex.tokens("an entity");
          // point: tag x y z nphys tags...; others: tag 6 box coordinates nphys tags... nbound ...
          const std::size_t nphys_at = dim == 0 ? 4 : 7;
          if (t.size() <= nphys_at) lex.fail("entity line too short");
          const int tag = static_cast<int>(lex.to_int(t[0], "entity tag"));
          const long long nphys = lex.to_int(t[nphys_at], "number of physical tags");
          if (nphys < 0 || t.size() < nphys_at + 1 + nphys) lex.fail("entity line too short for its physical tags");
          auto& phys = entity_physicals[{dim, tag}];
          for (long long p = 0; p < nphys; ++p)
            phys.push_back(static_cast<int>(std::abs(lex.to_int(t[nphys_at + 1 + p], "physical tag"))));
        }
      lex.expect_end("Entities");
      have_entities = true;
    } else if (s == "$Nodes") {
      const auto h = lex.ints("numEntityBlocks numNodes minNodeTag maxNodeTag", 4);
      const int header_line = lex.line_number();
      long long total = 0;
      for (long long b = 0; b < h[0]; ++b) {
        const auto bh = lex.ints("entityDim entityTag parametric numNodesInBlock", 4);
        if (bh[2] != 0) lex.fail("parametric node coordinates are not supported");
        const long long count = bh[3];
        std::vector<long long> tags(count);
        for (long long i = 0; i < count; ++i) {
          const auto t = lex.ints("a node tag", 1);
          tags[i] = t[0];
        }
        for (long long i = 0; i < count; ++i) {
          const auto t = lex.tokens("node coordinates");
          if (t.size() < 3) lex.fail("expected 3 node coordinates, got " + std::to_string(t.size()));
          Eigen::Vector3d x(lex.to_double(t[0], "x"), lex.to_double(t[1], "y"), lex.to_double(t[2], "z"));
          if (!node_xyz.emplace(tags[i], x).second) lex.fail("node " + std::to_string(tags[i]) + " defined twice");
          node_order.push_back(tags[i]);
        }
        total += count;
      }
      if (total != h[1]) lex.fail_at(header_line, "$Nodes header announces " + std::to_string(h[1]) + " nodes, blocks hold " + std::to_string(total));
      lex.expect_end("Nodes");
      have_nodes = true;
    } else if (s == "$Elements") {
      const auto h = lex.ints("numEntityBlocks numElements minElementTag maxElementTag", 4);
      const int header_line = lex.line_number();
      long long total = 0;
      for (long long b = 0; b < h[0]; ++b) {
        const auto bh = lex.ints("entityDim entityTag elementType numElementsInBlock", 4);
        RawElements blk{static_cast<int>(bh[0]), static_cast<int>(bh[1]), static_cast<int>(bh[2]), {}, {}};
        const int nn = gmsh_nodes_per_element(blk.type);
        if (nn < 0) lex.fail("unsupported element type " + std::to_string(blk.type));
        if (blk.type == 11) lex.fail("10-node tetrahedra are not supported (mesh with Mesh.ElementOrder = 1)");
        if (blk.dim == 3 && blk.type != 4)
          lex.fail("volume element type " + std::to_string(blk.type) + " is not a 4-node tetrahedron");
        for (long long i = 0; i < bh[3]; ++i) {
          auto t = lex.ints("an element", 1);
          if (static_cast<int>(t.size()) != nn + 1)
            lex.fail("element of type " + std::to_string(blk.type) + " needs " + std::to_string(nn) +
                     " nodes, got " + std::to_string(t.size() - 1));
          for (std::size_t k = 1; k < t.size(); ++k)
            if (!node_xyz.count(t[k])) lex.fail("element " + std::to_string(t[0]) + " uses undefined node " + std::to_string(t[k]));
          blk.nodes.emplace_back(t.begin() + 1, t.end());
          blk.lines.push_back(lex.line_number());
        }
        total += bh[3];
        element_blocks.push_back(std::move(blk));
      }
      if (total != h[1]) lex.fail_at(header_line, "$Elements header announces " + std::to_string(h[1]) + " elements, blocks hold " + std::to_string(total));
      lex.expect_end("Elements");
      have_elements = true;
    } else if (s.size() > 1 && s[0] == '$' && s.rfind("$End", 0) != 0) {
      // Any other section ($NodeData, $Periodic, ...): skip to its end.
      const std::string end = "$End" + s.substr(1);
      for (;;) {
        const auto t = lex.tokens(end.c_str());
        if (!t.empty() && t[0] == end) break;
      }
    } else {
      lex.fail("unexpected '" + s + "' outside a section");
    }
  }
  const std::string file = path.string();
  if (!have_format) throw std::invalid_argument(file + ": not a Gmsh mesh ($MeshFormat missing)");
  if (!have_nodes) throw std::invalid_argument(file + ": $Nodes section missing");
  if (!have_elements) throw std::invalid_argument(file + ": $Elements section missing");
  if (!have_entities) throw std::invalid_argument(file + ": $Entities section missing (needed to map entities to physical groups)");

  auto group_name = [&](int dim, int tag) {
    const auto it = physical_names.find({dim, tag});
    return it != physical_names.end() ? it->second : "physical_" + std::to_string(dim) + "_" + std::to_string(tag);
  };

  // Tets first: they decide which nodes the mesh has (in file order of the nodes).
  Mesh mesh;
  std::map<std::string, int> region_index;
  std::vector<std::array<long long, 4>> tet_tags;
  std::vector<int> tet_lines;
  for (const auto& blk : element_blocks) {
    if (blk.dim != 3) continue;
    const auto it = entity_physicals.find({3, blk.entity});
    std::string name;
    if (it == entity_physicals.end() || it->second.empty()) {
      name = "volume_" + std::to_string(blk.entity);   // a volume without a physical group
    } else {
      name = group_name(3, it->second.front());
    }
    auto [rit, inserted] = region_index.emplace(name, static_cast<int>(mesh.region_names.size()));
    if (inserted) mesh.region_names.push_back(name);
    for (std::size_t i = 0; i < blk.nodes.size(); ++i) {
      tet_tags.push_back({blk.nodes[i][0], blk.nodes[i][1], blk.nodes[i][2], blk.nodes[i][3]});
      tet_lines.push_back(blk.lines[i]);
      mesh.tet_region.push_back(rit->second);
    }
  }
  if (tet_tags.empty()) throw std::invalid_argument(file + ": no 4-node tetrahedra (element type 4)");

  std::unordered_map<long long, int> index;
  {
    std::set<long long> used;
    for (const auto& t : tet_tags) used.insert(t.begin(), t.end());
    int next = 0;
    for (long long tag : node_order)
      if (used.count(tag)) index.emplace(tag, next++);
    mesh.nodes.resize(3, next);
    for (const auto& [tag, i] : index) mesh.nodes.col(i) = node_xyz.at(tag);
  }
  for (std::size_t e = 0; e < tet_tags.size(); ++e) {
    std::array<int, 4> t{index.at(tet_tags[e][0]), index.at(tet_tags[e][1]), index.at(tet_tags[e][2]),
                         index.at(tet_tags[e][3])};
    if (tet_volume(mesh.nodes, t) < 0.0) std::swap(t[1], t[2]);   // reorient (Gmsh keeps its own)
    mesh.tets.push_back(t);
  }
  try {
    check_mesh(mesh);
  } catch (const std::invalid_argument& e) {
    // Name the element by its line in the file too.
    const std::string what = e.what();
    const auto pos = what.find("tet ");
    if (pos == 0) {
      const std::size_t num = std::stoul(what.substr(4));
      if (num < tet_lines.size())
        throw std::invalid_argument(file + ":" + std::to_string(tet_lines[num]) + ": " + what);
    }
    throw std::invalid_argument(file + ": " + what);
  }

  // Lower-dimensional physical groups: node sets (all their element nodes) and face sets.
  for (const auto& blk : element_blocks) {
    if (blk.dim == 3) continue;
    const auto it = entity_physicals.find({blk.dim, blk.entity});
    if (it == entity_physicals.end()) continue;
    for (int phys : it->second) {
      const std::string name = group_name(blk.dim, phys);
      auto& set = mesh.node_sets[name];
      for (std::size_t i = 0; i < blk.nodes.size(); ++i) {
        for (long long tag : blk.nodes[i]) {
          const auto n = index.find(tag);
          if (n == index.end())
            throw std::invalid_argument(file + ":" + std::to_string(blk.lines[i]) + ": node " + std::to_string(tag) +
                                        " of physical group '" + name + "' is not on any tetrahedron");
          set.push_back(n->second);
        }
        if (blk.type == 2)
          mesh.face_sets[name].push_back({index.at(blk.nodes[i][0]), index.at(blk.nodes[i][1]), index.at(blk.nodes[i][2])});
      }
    }
  }
  for (auto& [name, set] : mesh.node_sets) sort_unique(set);
  return mesh;
}

std::vector<int> volume_patches(const Mesh& mesh, int tets_per_patch) {
  if (tets_per_patch < 1) throw std::invalid_argument("volume_patches: tets_per_patch must be >= 1");
  const int ne = mesh.num_tets();
  // Face neighbours: sort the faces by their node triples; an interior face appears twice.
  std::vector<std::array<int, 4>> neighbour(ne, {-1, -1, -1, -1});
  {
    struct Face {
      std::array<int, 3> nodes;
      int tet, local;
    };
    std::vector<Face> faces;
    faces.reserve(4 * static_cast<std::size_t>(ne));
    for (int e = 0; e < ne; ++e)
      for (int f = 0; f < 4; ++f) {
        Face face{{}, e, f};
        for (int i = 0, q = 0; i < 4; ++i)
          if (i != f) face.nodes[q++] = mesh.tets[e][i];
        std::sort(face.nodes.begin(), face.nodes.end());
        faces.push_back(face);
      }
    std::sort(faces.begin(), faces.end(), [](const Face& a, const Face& b) {
      return a.nodes != b.nodes ? a.nodes < b.nodes : a.tet < b.tet;
    });
    for (std::size_t i = 0; i + 1 < faces.size(); ++i)
      if (faces[i].nodes == faces[i + 1].nodes) {
        neighbour[faces[i].tet][faces[i].local] = faces[i + 1].tet;
        neighbour[faces[i + 1].tet][faces[i + 1].local] = faces[i].tet;
      }
  }
  std::vector<int> patch(ne, -1);
  std::vector<int> members, nodes;
  int grown = 0;
  for (int seed = 0; seed < ne; ++seed) {
    if (patch[seed] >= 0) continue;
    const int id = grown++;
    members.assign(1, seed);
    nodes.assign(mesh.tets[seed].begin(), mesh.tets[seed].end());
    patch[seed] = id;
    while (static_cast<int>(members.size()) < tets_per_patch) {
      int best = -1, best_new = 5;
      for (int m : members)
        for (int u : neighbour[m]) {
          if (u < 0 || patch[u] >= 0 || mesh.tet_region[u] != mesh.tet_region[seed]) continue;
          int added = 0;
          for (int a : mesh.tets[u]) added += std::find(nodes.begin(), nodes.end(), a) == nodes.end();
          if (added < best_new || (added == best_new && u < best)) {
            best = u;
            best_new = added;
          }
        }
      if (best < 0) break;
      patch[best] = id;
      members.push_back(best);
      for (int a : mesh.tets[best])
        if (std::find(nodes.begin(), nodes.end(), a) == nodes.end()) nodes.push_back(a);
    }
  }
  // Small patches (a region's leftovers) would each constrain their volume almost like a single
  // locking tet: merge them into a neighbour.
  std::vector<std::vector<int>> tets_of(grown);
  for (int e = 0; e < ne; ++e) tets_of[patch[e]].push_back(e);
  for (std::size_t p = 0; p < tets_of.size(); ++p) {
    if (tets_of[p].empty() || 2 * static_cast<int>(tets_of[p].size()) >= tets_per_patch) continue;
    int target = -1;
    for (int e : tets_of[p])
      for (int u : neighbour[e]) {
        if (u < 0 || patch[u] == static_cast<int>(p) || mesh.tet_region[u] != mesh.tet_region[e]) continue;
        const int q = patch[u];
        if (target < 0 || tets_of[q].size() < tets_of[target].size() ||
            (tets_of[q].size() == tets_of[target].size() && q < target))
          target = q;
      }
    if (target < 0) continue;   // an isolated piece of its region: keep it as it is
    for (int e : tets_of[p]) patch[e] = target;
    tets_of[target].insert(tets_of[target].end(), tets_of[p].begin(), tets_of[p].end());
    tets_of[p].clear();
  }
  // Number the patches by their lowest tet.
  std::vector<int> number(grown, -1);
  int count = 0;
  for (int e = 0; e < ne; ++e) {
    if (number[patch[e]] < 0) number[patch[e]] = count++;
    patch[e] = number[patch[e]];
  }
  return patch;
}

Mesh box_mesh(const Eigen::Vector3d& lower, const Eigen::Vector3d& upper, int nx, int ny, int nz) {
  if (nx < 1 || ny < 1 || nz < 1) throw std::invalid_argument("box_mesh: the divisions must be >= 1");
  if (!((upper - lower).minCoeff() > 0.0)) throw std::invalid_argument("box_mesh: upper must exceed lower in x, y and z");
  const int n[3] = {nx, ny, nz};
  auto id = [&](int i, int j, int k) { return i + (nx + 1) * (j + (ny + 1) * k); };
  Mesh mesh;
  mesh.nodes.resize(3, (nx + 1) * (ny + 1) * (nz + 1));
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        const Eigen::Vector3d t(double(i) / nx, double(j) / ny, double(k) / nz);
        mesh.nodes.col(id(i, j, k)) = lower + (upper - lower).cwiseProduct(t);
      }
  // Kuhn (Freudenthal) subdivision: 6 tets along the main diagonal of each hex, one per
  // permutation of the axes. It is invariant under translation, so neighbouring hexes split
  // their shared face along the same diagonal: the mesh is conforming.
  static constexpr int kPerm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        for (const auto& p : kPerm) {
          int c[3] = {i, j, k};
          std::array<int, 4> t{};
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            t[s + 1] = id(c[0], c[1], c[2]);
          }
          if (tet_volume(mesh.nodes, t) < 0.0) std::swap(t[1], t[2]);
          mesh.tets.push_back(t);
        }
  mesh.tet_region.assign(mesh.tets.size(), 0);
  mesh.region_names = {"solid"};
  const char* names[3][2] = {{"xmin", "xmax"}, {"ymin", "ymax"}, {"zmin", "zmax"}};
  for (int d = 0; d < 3; ++d)
    for (int side = 0; side < 2; ++side) {
      auto& set = mesh.node_sets[names[d][side]];
      for (int k = 0; k <= nz; ++k)
        for (int j = 0; j <= ny; ++j)
          for (int i = 0; i <= nx; ++i) {
            const int c[3] = {i, j, k};
            if (c[d] == side * n[d]) set.push_back(id(i, j, k));
          }
      sort_unique(set);
      mesh.face_sets[names[d][side]];
    }
  for (const auto& f : boundary_faces(mesh.nodes, mesh.tets)) {
    const Eigen::Vector3d c = (mesh.nodes.col(f[0]) + mesh.nodes.col(f[1]) + mesh.nodes.col(f[2])) / 3.0;
    const Eigen::Vector3d h = (upper - lower).cwiseQuotient(Eigen::Vector3d(nx, ny, nz));
    for (int d = 0; d < 3; ++d) {
      if (std::abs(c[d] - lower[d]) < 1e-6 * h[d]) mesh.face_sets[names[d][0]].push_back(f);
      if (std::abs(c[d] - upper[d]) < 1e-6 * h[d]) mesh.face_sets[names[d][1]].push_back(f);
    }
  }
  return mesh;
}

std::array<std::array<int, 4>, 3> prism_tets(const std::array<int, 3>& tri, int layer, int nodes_per_layer) {
  std::array<int, 3> v = tri;
  std::sort(v.begin(), v.end());
  const int i0 = layer * nodes_per_layer + v[0], j0 = layer * nodes_per_layer + v[1],
            k0 = layer * nodes_per_layer + v[2];
  const int i1 = i0 + nodes_per_layer, j1 = j0 + nodes_per_layer, k1 = k0 + nodes_per_layer;
  return {std::array<int, 4>{i0, j0, k0, k1}, std::array<int, 4>{i0, j0, j1, k1},
          std::array<int, 4>{i0, i1, j1, k1}};
}

DiscTriangulation unit_disc(int rings) {
  if (rings < 1) throw std::invalid_argument("unit_disc: need at least one ring");
  DiscTriangulation d;
  d.points.push_back(Eigen::Vector2d::Zero());
  std::vector<int> ring_start{0};
  for (int m = 1; m <= rings; ++m) {
    ring_start.push_back(static_cast<int>(d.points.size()));
    for (int k = 0; k < 6 * m; ++k) {
      const double a = 2.0 * M_PI * k / (6.0 * m);
      d.points.emplace_back(double(m) / rings * std::cos(a), double(m) / rings * std::sin(a));
    }
  }
  auto add_tri = [&](int a, int b, int c) {
    const Eigen::Vector2d u = d.points[b] - d.points[a], v = d.points[c] - d.points[a];
    if (u.x() * v.y() - u.y() * v.x() < 0) std::swap(b, c);
    d.triangles.push_back({a, b, c});
  };
  for (int k = 0; k < 6; ++k) add_tri(0, ring_start[1] + k, ring_start[1] + (k + 1) % 6);
  for (int m = 2; m <= rings; ++m) {
    // Zip ring m−1 (inner, 6(m−1) nodes) and ring m (outer, 6m) by angle.
    const int ni = 6 * (m - 1), no = 6 * m;
    int i = 0, j = 0;
    while (i < ni || j < no) {
      const double ai = double(i + 1) / ni, aj = double(j + 1) / no;   // next angles / 2π
      const int inner = ring_start[m - 1] + i % ni, outer = ring_start[m] + j % no;
      if (j < no && (i >= ni || aj <= ai)) {
        add_tri(inner, outer, ring_start[m] + (j + 1) % no);
        ++j;
      } else {
        add_tri(inner, outer, ring_start[m - 1] + (i + 1) % ni);
        ++i;
      }
    }
  }
  return d;
}

const char* to_string(SpindleProfile profile) {
  return profile == SpindleProfile::kept_belly ? "kept-belly" : "fusiform";
}

std::optional<SpindleProfile> parse_spindle_profile(std::string_view name) {
  if (name == "fusiform") return SpindleProfile::fusiform;
  if (name == "kept-belly") return SpindleProfile::kept_belly;
  return std::nullopt;
}

double spindle_radius(const SpindleOptions& o, double z) {
  const double L = o.length, z1 = o.tendon_fraction * L, z2 = (o.tendon_fraction + o.transition_fraction) * L;
  if (z <= z1 || z >= L - z1) return o.tendon_radius;
  const double rise = o.belly_radius - o.tendon_radius;
  if (o.profile == SpindleProfile::kept_belly) {
    if (z >= z2 && z <= L - z2) return o.belly_radius;
    const double t = z < z2 ? (z - z1) / (z2 - z1) : (L - z1 - z) / (z2 - z1);
    return o.tendon_radius + rise * t * t * (3.0 - 2.0 * t);
  }
  const double sn = std::sin(M_PI * (z - z1) / (L - 2 * z1));
  return o.tendon_radius + rise * sn * sn;
}

Mesh spindle_mesh(const SpindleOptions& o) {
  if (!(o.length > 0 && o.belly_radius > 0 && o.tendon_radius > 0 && o.tendon_radius <= o.belly_radius))
    throw std::invalid_argument("spindle_mesh: need length > 0 and 0 < tendon_radius <= belly_radius");
  if (!(o.tendon_fraction > 0 && o.transition_fraction > 0 && 2 * (o.tendon_fraction + o.transition_fraction) < 1))
    throw std::invalid_argument("spindle_mesh: need tendon_fraction, transition_fraction > 0 with 2 (sum) < 1");
  if (!(o.refinement > 0 && o.refinement < 100)) throw std::invalid_argument("spindle_mesh: refinement must be in (0, 100)");

  const int M = std::max(1, static_cast<int>(std::lround(3.0 * o.refinement)));
  const DiscTriangulation disc = unit_disc(M);
  const auto& disk = disc.points;
  const auto& tris = disc.triangles;

  // Axial layers: boundaries at the region interfaces; spacing ≈ 2 r(z) / M so that elements keep
  // an aspect ratio near 2 from the thin tendons to the belly.
  const double L = o.length;
  const double z1 = o.tendon_fraction * L, z2 = (o.tendon_fraction + o.transition_fraction) * L;
  const double cuts[6] = {0.0, z1, z2, L - z2, L - z1, L};
  std::vector<double> zs{0.0};
  std::vector<int> layer_region;
  for (int seg = 0; seg < 5; ++seg) {
    const double a = cuts[seg], b = cuts[seg + 1];
    // Cumulative "number of elements" ∫ ds / h(z), h = 2 r / M, by the midpoint rule. For the
    // kept-belly profile s is the arc length of the outline, so that its steep flares (a slope
    // of up to 2 over the default transition zone) get layers of their own; the fusiform
    // profile, whose slope stays below 0.32, is spaced along z (its meshes are those measured
    // in docs/fe.md §8).
    const int samples = 2000;
    const double dz = (b - a) / samples;
    std::vector<double> cum(samples + 1, 0.0);
    for (int q = 0; q < samples; ++q) {
      const double z = a + (q + 0.5) * dz;
      double ds = dz;
      if (o.profile == SpindleProfile::kept_belly) {
        const double slope = (spindle_radius(o, z + 0.5 * dz) - spindle_radius(o, z - 0.5 * dz)) / dz;
        ds *= std::sqrt(1.0 + slope * slope);
      }
      cum[q + 1] = cum[q] + ds / (2.0 * spindle_radius(o, z) / M);
    }
    const int layers = std::max(1, static_cast<int>(std::lround(cum.back())));
    for (int l = 1; l <= layers; ++l) {
      const double target = cum.back() * l / layers;
      const auto it = std::lower_bound(cum.begin(), cum.end(), target);
      const int q = std::clamp(static_cast<int>(it - cum.begin()), 1, samples);
      const double f = (target - cum[q - 1]) / (cum[q] - cum[q - 1]);
      zs.push_back(l == layers ? b : a + (q - 1 + f) * (b - a) / samples);
      layer_region.push_back(seg);
    }
  }

  const int nd = static_cast<int>(disk.size());
  const int nl = static_cast<int>(zs.size());
  Mesh mesh;
  mesh.region_names = {"tendon_proximal", "transition_proximal", "belly", "transition_distal", "tendon_distal"};
  mesh.nodes.resize(3, nd * nl);
  for (int l = 0; l < nl; ++l) {
    const double r = spindle_radius(o, zs[l]);
    for (int i = 0; i < nd; ++i) mesh.nodes.col(l * nd + i) = Eigen::Vector3d(r * disk[i].x(), r * disk[i].y(), zs[l]);
  }
  for (int l = 0; l + 1 < nl; ++l)
    for (const auto& tri : tris) {
      for (std::array<int, 4> t : prism_tets(tri, l, nd)) {
        if (tet_volume(mesh.nodes, t) < 0.0) std::swap(t[1], t[2]);
        mesh.tets.push_back(t);
        mesh.tet_region.push_back(layer_region[l]);
      }
    }
  auto& origin = mesh.node_sets["origin"];
  auto& insertion = mesh.node_sets["insertion"];
  for (int i = 0; i < nd; ++i) {
    origin.push_back(i);
    insertion.push_back((nl - 1) * nd + i);
  }
  auto& surface = mesh.node_sets["surface"];
  for (const auto& f : boundary_faces(mesh.nodes, mesh.tets)) {
    auto all_at = [&](double z) {
      return mesh.nodes(2, f[0]) == z && mesh.nodes(2, f[1]) == z && mesh.nodes(2, f[2]) == z;
    };
    const char* set = all_at(0.0) ? "origin" : all_at(L) ? "insertion" : "surface";
    mesh.face_sets[set].push_back(f);
    if (set[0] == 's') surface.insert(surface.end(), f.begin(), f.end());
  }
  sort_unique(surface);
  check_mesh(mesh);
  return mesh;
}

}  // namespace prestretch::fe
