#pragma once
// A quasi-static finite-strain problem on a Tet4 mesh: regions with the muscle-tendon law,
// fibre directions, Dirichlet conditions, dead surface tractions, gravity, an optional rigid
// hinge (a rigid body rotating about a fixed axis that carries a node set), and a sequence of
// load steps whose targets are ramped linearly from the previous step's end values.
// Units: mm, N, MPa, t (tonne), s; angles in radians, moments in N·mm.
#include <Eigen/Dense>
#include <array>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fe_backend/fe/material.hpp"
#include "fe_backend/fe/mesh.hpp"

namespace prestretch::fe {

// Material and fibre direction of one mesh region (matched by name to Mesh::region_names).
struct RegionSetup {
  std::string name;
  MaterialParameters material;
  Eigen::Vector3d fibre = Eigen::Vector3d::UnitZ();   // reference direction, normalized on use
  double density = 1.06e-9;                           // t/mm³ (muscle)
};

// Prescribed displacement on a node set. Components with fixed[c] == false are free.
// The prescribed value is `displacement` times the current LoadValues::displacement_scale,
// so a step ramps it by ramping the scale.
struct DirichletCondition {
  std::string node_set;
  std::array<bool, 3> fixed{true, true, true};
  Eigen::Vector3d displacement = Eigen::Vector3d::Zero();   // mm, at scale 1
};

// Dead traction on reference boundary triangles (MPa = N/mm² of reference area), times the current
// LoadValues::traction_scale.
struct Traction {
  std::string face_set;
  Eigen::Vector3d traction = Eigen::Vector3d::Zero();
};

// A rigid body rotating about the fixed axis through `axis_point` along `axis_direction`.
// The nodes of `node_set` are carried: x = c + R(θ)(X − c) (Rodrigues), so they add no
// unknowns; θ is one extra unknown (moment mode) or prescribed (angle mode). θ is measured from
// the reference configuration, positive by the right-hand rule about axis_direction.
// The body's own weight (mass at centre_of_mass, carried) is loaded by the step's gravity.
struct RigidHinge {
  std::string node_set;
  Eigen::Vector3d axis_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_direction = Eigen::Vector3d::UnitZ();   // normalized on use
  double mass = 0.0;                                            // t
  Eigen::Vector3d centre_of_mass = Eigen::Vector3d::Zero();     // reference position, mm
  // Joint stops: outside [angle_min, angle_max] (rad, θ = 0 the reference pose) a rotational
  // spring of stop_stiffness (N·mm/rad) adds stop_stiffness · (θ − bound) to the moment balance
  // (0: no stops).
  double angle_min = -1e300, angle_max = 1e300;
  double stop_stiffness = 0.0;
  // > 0 (mm): following frames. A free node at distance d < follow_length from the carried nodes
  // (along the mesh's edges, reference lengths) is solved for in a frame that turns with the
  // hinge by w θ, w = 1 − d / follow_length: x = c + R(w θ)(X − c + v), v its unknowns. A change
  // of variables (the same equilibria): next to the carried nodes a Newton step then moves the
  // free nodes on the arcs the carried ones follow instead of along their tangents
  // (docs/fe.md §2). Nodes with a prescribed component do not follow. 0: off.
  double follow_length = 0.0;
  // Following weights given per node (empty: none; else one per mesh node, in [0, 1]): a free
  // node follows with the larger of its weight here and its follow_length weight. For nodes far
  // along the mesh from the carried ones that still turn with them: the arm's brachioradialis
  // belly lies along the forearm, 60-200 mm from its insertion (docs/arm.md "Following frames
  // past the elbow").
  std::vector<double> follow_weights;
};

// Frictionless penalty contact of deformable nodes with a rigid capsule (the segment a-b swept by
// a sphere of `radius`, reference position): energy ½ k (radius − d)² per candidate node at
// distance d < radius from the segment (fe/contact.hpp). A capsule that moves with the hinge is
// carried like the hinge's nodes, so its contact forces also load θ. Only free nodes (not carried,
// not fully prescribed) of `node_set` take part; they are declared here so the sparsity pattern
// holds their coupling to θ.
struct ContactCapsule {
  std::string name;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();   // mm
  double radius = 0.0;                 // mm
  bool moves_with_hinge = false;
  std::string node_set;                // candidate nodes
  double stiffness = 0.0;              // penalty k, N/mm per node
  // > 0: the force k·gap is rounded to k·gap²/(2s) for gap < s (mm), so the contact stiffness
  // grows continuously from 0 and Newton does not chatter at the onset of contact.
  double smoothing = 0.0;
};

// A linear spring from node `node` to a rigid anchor point (reference position; carried by the
// hinge when anchor_moves_with_hinge): energy ½ k (ℓ − ℓ0)², ℓ = |x − p|, ℓ0 the rest length
// (negative: the reference distance). E.g. an elastic band of modulus E, cross-section A and
// length L is k = E A / L shared by the nodes it holds.
struct AnchorSpring {
  std::string name;
  int node = -1;
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();   // mm
  bool anchor_moves_with_hinge = false;
  double stiffness = 0.0;              // N/mm
  double rest_length = -1.0;           // mm
};

// Frictionless penalty contact of the nodes of `node_set` with the outer boundary of the tets of
// `master_regions` (a deformable body, e.g. one muscle; fe/surface_contact.hpp): energy ½ k d²
// per node at depth d inside. Pairs (node, boundary triangle) closer than search_radius where a
// solve starts are its candidates; depths above max_depth are taken for the far side of a thin
// body and ignored. Nodes of the master body itself and nodes carried by the hinge take no part.
struct SurfaceContact {
  std::string name;
  std::string node_set;                    // slave candidates
  std::vector<std::string> master_regions;
  double stiffness = 0.0;                  // penalty k, N/mm per node
  double search_radius = 5.0;              // mm
  double max_depth = 3.0;                  // mm
  double smoothing = 0.0;                  // mm: rounded onset of the force (as ContactCapsule)
  // The tangent with the triangle's turning and the closest point's sliding (false: exact in the
  // slave node only, fe/surface_contact.hpp).
  bool exact_tangent = true;
};

enum class HingeMode { moment, angle };

// Every quantity a load step ramps. A State carries the values reached so far.
struct LoadValues {
  std::vector<FibreLoad> fibre;        // per region index (pre-stretch ε_pre, activation α)
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();   // mm/s²
  double traction_scale = 0.0;
  double displacement_scale = 0.0;
  HingeMode hinge_mode = HingeMode::moment;
  double hinge_moment = 0.0;           // N·mm about the axis (moment mode)
  double hinge_angle = 0.0;            // rad (angle mode)
};

// One load step: the targets reached at its end. Unset targets keep the previous values.
// Switching the hinge from angle to moment mode ramps the moment from the reaction moment at the
// end of the previous step (so "hold the angle, then keep the moment that held it" is two steps).
struct LoadStep {
  std::string name;
  std::map<std::string, FibreLoad> fibre;        // region name -> target
  std::optional<Eigen::Vector3d> gravity;        // mm/s²
  std::optional<double> traction_scale;
  std::optional<double> displacement_scale;
  std::optional<double> hinge_moment;            // N·mm: puts the hinge in moment mode
  std::optional<double> hinge_angle;             // rad: puts the hinge in angle mode
  int increments = 10;                           // initial number of equal increments
};

// Over what the volumetric energy U(J) is evaluated (assembly.hpp, docs/fe.md §1). Both keep a
// Tet4 mesh free of volumetric locking at k/μ ≈ 470; they differ in the matrix stencil.
enum class VolumeAveraging {
  nodal,   // one volume per node, v_a = Σ_{e∋a} v_e / 4 (Bonet & Burton 1998): the 2-ring stencil
  patch,   // one volume per patch of about six face-connected tets (fe::volume_patches): the mean
           // dilatation of the patch, as in F-bar patches (de Souza Neto et al. 2005); the
           // stencil of the patch nodes, with less fill in the factor (docs/fe.md §8)
};

// "nodal" or "patch", the names of problem files, backend specs and benchmarks.
const char* to_string(VolumeAveraging averaging);
// The averaging of that name; nullopt for any other string.
std::optional<VolumeAveraging> parse_volume_averaging(std::string_view name);

struct Problem {
  Mesh mesh;
  VolumeAveraging volume_averaging = VolumeAveraging::patch;
  std::vector<RegionSetup> regions;              // one per mesh region, any order (by name)
  std::vector<Eigen::Vector3d> tet_fibre;        // optional per-tet fibre field (overrides region)
  std::vector<DirichletCondition> dirichlet;
  std::vector<Traction> tractions;
  std::optional<RigidHinge> hinge;
  std::vector<ContactCapsule> contacts;          // rigid-capsule penalty contact (fe/contact.hpp)
  std::vector<AnchorSpring> springs;             // node-to-rigid-anchor springs (fe/contact.hpp)
  std::vector<SurfaceContact> surface_contacts;  // deformable-body contact (fe/surface_contact.hpp)
  std::vector<LoadStep> steps;
};

// Throws std::invalid_argument naming the region, set, step or field that is wrong: missing region
// setups, unknown node/face sets, zero fibre vectors, invalid material parameters, a node both
// carried by the hinge and prescribed, hinge targets without a hinge, non-positive increments.
void validate(const Problem& problem);

}  // namespace prestretch::fe
