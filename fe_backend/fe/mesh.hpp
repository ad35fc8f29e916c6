#pragma once
// Linear tetrahedral meshes with named regions and boundary sets. Coordinates in mm.
#include <Eigen/Dense>
#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace prestretch::fe {

struct Mesh {
  Eigen::Matrix3Xd nodes;                         // reference coordinates, one column per node
  std::vector<std::array<int, 4>> tets;           // node indices, positive volume
  std::vector<int> tet_region;                    // region index per tet
  std::vector<std::string> region_names;          // region index -> name
  std::map<std::string, std::vector<int>> node_sets;                  // sorted, unique
  std::map<std::string, std::vector<std::array<int, 3>>> face_sets;   // boundary triangles

  int num_nodes() const { return static_cast<int>(nodes.cols()); }
  int num_tets() const { return static_cast<int>(tets.size()); }
  int region(const std::string& name) const;      // throws naming the regions there are
  const std::vector<int>& node_set(const std::string& name) const;  // throws likewise
};

// Boundary triangles of a tet list (faces used by one tet only), oriented with the outward normal
// (b − a) × (c − a) pointing away from the tet's fourth node.
std::vector<std::array<int, 3>> boundary_faces(const Eigen::Matrix3Xd& nodes,
                                               const std::vector<std::array<int, 4>>& tets);

// Signed volume of a tet (positive for the orientation the solver expects).
double tet_volume(const Eigen::Matrix3Xd& nodes, const std::array<int, 4>& tet);

// Throws std::invalid_argument naming the first inverted or degenerate element, out-of-range node
// indices or a region index without a name.
void check_mesh(const Mesh& mesh);

// Patches of face-connected tets of one region, about `tets_per_patch` each: the volume groups of
// the patch-averaged volumetric energy (assembly.hpp, docs/fe.md §1). A patch grows from the
// lowest-numbered free tet by the face neighbour that adds the fewest new nodes (compact patches
// keep the matrix stencil small); a patch that ends with fewer than half the target is merged
// into its smallest face neighbour of the same region. Deterministic. Returns the patch of each
// tet; patches are numbered 0, 1, ... in the order of their lowest tet.
std::vector<int> volume_patches(const Mesh& mesh, int tets_per_patch = 6);

// Gmsh .msh 4.1 ASCII: 4-node tets (type 4) become elements, their physical volume groups regions;
// physical surface/curve/point groups become node_sets (and face_sets for triangles).
// Errors name the file and line.
Mesh read_gmsh(const std::filesystem::path& path);

// An axis-aligned box split into nx*ny*nz hexahedra of 6 tets each (conforming). One region
// "solid"; node and face sets "xmin", "xmax", "ymin", "ymax", "zmin", "zmax".
Mesh box_mesh(const Eigen::Vector3d& lower, const Eigen::Vector3d& upper, int nx, int ny, int nz);

// The unit disc in `rings` concentric rings, ring m holding 6m nodes (a hexagonal pattern of
// near-equilateral triangles): 6 rings² counter-clockwise triangles. The cross-section of the
// swept meshes (spindle, muscle tubes).
struct DiscTriangulation {
  std::vector<Eigen::Vector2d> points;
  std::vector<std::array<int, 3>> triangles;
};
DiscTriangulation unit_disc(int rings);

// The 3 tets of the prism between triangle `tri` on layer `layer` and its copy on layer + 1 of a
// swept mesh with `nodes_per_layer` nodes per layer. Quad faces are split through the vertex with
// the smallest global index (Dompierre et al. 1999), so neighbouring prisms split shared faces
// alike. Orientation is left to the caller.
std::array<std::array<int, 4>, 3> prism_tets(const std::array<int, 3>& tri, int layer, int nodes_per_layer);

// How a spindle's section goes from the tendons to the belly.
enum class SpindleProfile {
  // A sin² bulge from the tendon radius where the tendons end to belly_radius at mid-length, over
  // transition zones and belly alike: the belly's ends are narrow, so an isometric contraction
  // pulls them onto the descending limb of the force–length curve, where they localize
  // (docs/fe.md §8).
  fusiform,
  // The belly keeps belly_radius from one transition zone to the other, and a smooth step
  // (3t² − 2t³) in each transition zone takes it down to the tendon radius: the profile of the
  // elbow model's muscles (docs/arm_geometry.md), whose bellies keep their PCSA.
  kept_belly,
};
const char* to_string(SpindleProfile profile);   // "fusiform", "kept-belly"
// "fusiform" or "kept-belly"; nothing for any other name.
std::optional<SpindleProfile> parse_spindle_profile(std::string_view name);

// A spindle (muscle-like) along +z of the given length and belly radius (mm), narrowing to the
// tendon radius at both ends. Regions "tendon_proximal", "transition_proximal", "belly",
// "transition_distal", "tendon_distal"; node sets "origin" (z = 0 end) and "insertion" (z = length).
// `refinement` scales the element count (about 5k tets at 1 for the fusiform profile,
// ~refinement^3 growth).
struct SpindleOptions {
  double length = 100.0, belly_radius = 10.0, tendon_radius = 3.0;
  double tendon_fraction = 0.15, transition_fraction = 0.05;   // of the length, each end
  double refinement = 1.0;
  SpindleProfile profile = SpindleProfile::fusiform;
};
// The section radius (mm) of the spindle at axial position z (mm).
double spindle_radius(const SpindleOptions& options, double z);
Mesh spindle_mesh(const SpindleOptions& options);

}  // namespace prestretch::fe
