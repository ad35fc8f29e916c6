#pragma once
// The embedded elbow model: a procedural, deterministic synthetic upper limb (DESIGN.md
// "Synthetic geometry") or a user's Gmsh mesh, ready for the FE core.
//
// Frame: elbow-centred humerus frame, mm: x anterior, y proximal, z lateral. The reference
// configuration of the mesh is the "segmented" pose Θ = Θ_ini = 62.1° (paper Table 3); the FE
// hinge angle θ is measured from it, so the elbow angle is Θ = Θ_ini + θ (positive = flexion).
#include <Eigen/Dense>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "fe_backend/arm/line_of_action.hpp"   // MuscleRole
#include "fe_backend/fe/mesh.hpp"

namespace prestretch::arm {

enum class MeshLevel { coarse, medium, fine };   // ≤ ~8k tets, ~60k, ≥ 640k (paper scale)
MeshLevel parse_mesh_level(std::string_view text);   // throws listing coarse|medium|fine
std::string to_string(MeshLevel level);

// One muscle-tendon complex. Its mesh regions are named "<name>.belly",
// "<name>.transition_proximal", "<name>.transition_distal", "<name>.tendon_proximal",
// "<name>.tendon_distal"; its node sets "<name>.origin" (tied to the humerus) and
// "<name>.insertion" (tied to the forearm).
struct MusclePart {
  std::string name;                  // anconeus, biceps, brachialis, brachioradialis, triceps
  std::string key;                   // design variable: an, bi, ba, br, tr
  MuscleRole role = MuscleRole::flexor;
  double tendon_prestretch = 0.0;        // paper Table 4
  double transition_prestretch = 0.0;    // paper Table 4
  std::string region(std::string_view part) const { return name + "." + std::string(part); }
  std::string origin_set() const { return name + ".origin"; }
  std::string insertion_set() const { return name + ".insertion"; }
};

// A bone surface as a capsule (segment a-b swept by a sphere of `radius`), given in the
// reference pose. Humerus capsules are fixed; forearm capsules move with the hinge.
struct Capsule {
  std::string name;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
  double radius = 0.0;
};

struct ArmModel {
  fe::Mesh mesh;                               // the five muscles (separate bodies, no shared nodes)
  std::vector<Eigen::Vector3d> tet_fibre;      // unit reference fibre direction per tet
  std::vector<MusclePart> muscles;             // anconeus, biceps, brachialis, brachioradialis, triceps
  std::vector<Capsule> humerus;                // fixed
  std::vector<Capsule> forearm;                // ulna + radius, carried by the hinge
  Eigen::Vector3d hinge_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d hinge_axis = Eigen::Vector3d::UnitZ();   // through the epicondyles (~3.5° off z)
  double theta_ini_deg = 62.1;
  double forearm_mass_t = 1.534e-3;            // forearm + hand (OpenSim arm26)
  Eigen::Vector3d forearm_centre_of_mass = Eigen::Vector3d::Zero();   // reference pose, mm
  std::string forearm_set = "forearm";         // node set carried by the hinge (all insertions)
  std::string humerus_set = "humerus";         // node set fixed in space (all origins)
};

struct ArmOptions {
  MeshLevel level = MeshLevel::coarse;
  bool exact_sections = false;   // TubeResolution::exact_area for every muscle
};

// Deterministic: the same options give the same mesh, bit for bit.
ArmModel build_arm(const ArmOptions& options);

// A user's segmented geometry: a Gmsh .msh with the region and node-set physical groups named as
// above. Throws std::invalid_argument naming the first missing group, before any solve.
ArmModel read_arm(const std::filesystem::path& msh_path);

}  // namespace prestretch::arm
