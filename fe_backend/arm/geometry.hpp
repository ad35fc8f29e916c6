#pragma once
// The procedural synthetic upper limb (DESIGN.md "Synthetic geometry"): bone capsules and five
// muscle-tendon complexes, each a tube swept along a smooth centreline from its origin on the
// humerus to its insertion on the forearm, in the reference pose Θ_ini = 62.1°.
//
// Frame: elbow-centred humerus frame, mm: x anterior, y proximal, z lateral. Forearm points are
// given in the fully extended pose (θ = 0, forearm along −y) and carried to the reference pose by
// the hinge rotation about the epicondylar axis (≈ 3.5° off z): x = c + R(Θ_ini)(X − c).
#include <Eigen/Dense>
#include <array>
#include <string>
#include <vector>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/fe/mesh.hpp"

namespace prestretch::arm {

// Rotation by `angle_rad` about the unit `axis` (Rodrigues).
Eigen::Matrix3d axis_rotation(const Eigen::Vector3d& axis, double angle_rad);

// Signed distance (mm) of p from the capsule surface: negative inside.
double capsule_distance(const Capsule& capsule, const Eigen::Vector3d& p);

// Elliptical cross-section semi-axes (mm): `wide` along the section's N direction (the component
// of z normal to the centreline, i.e. roughly medio-lateral), `thin` along B = T × N.
struct Section {
  double wide = 1.0, thin = 1.0;
  double area() const;   // π wide thin
};

// How a muscle is built: centreline control points in the reference pose (first = origin,
// last = insertion), the belly section (area = PCSA) and the two tendon sections, and the axial
// extent of the five regions as fractions of the arc length (tendon_proximal,
// transition_proximal, belly, transition_distal, tendon_distal; they sum to 1).
struct TubeSpec {
  std::string name, key;
  MuscleRole role = MuscleRole::flexor;
  std::vector<Eigen::Vector3d> control;   // reference pose, mm
  Section belly, tendon_proximal, tendon_distal;
  std::array<double, 5> region_fraction{0.1, 0.1, 0.6, 0.1, 0.1};
  double pcsa_mm2 = 0.0;
  double tendon_prestretch = 0.0, transition_prestretch = 0.0;   // paper Table 4
};

// A swept tube: the centreline sampled by arc length with a frame (T tangent, N, B) per sample,
// and the section as a function of arc length.
class Tube {
 public:
  explicit Tube(const TubeSpec& spec, int samples = 600);
  const TubeSpec& spec() const { return spec_; }
  double length() const { return length_; }
  // Arc-length positions of the six region bounds (0 ... length).
  const std::array<double, 6>& cuts() const { return cuts_; }
  Section section(double s) const;
  Eigen::Vector3d centre(double s) const;
  Eigen::Matrix3d frame(double s) const;   // columns T, N, B
  // Point of the section at arc length s, at (ξ, η) of the unit disc: c + wide ξ N + thin η B.
  Eigen::Vector3d point(double s, double xi, double eta) const;
  // Section-normalised radius ρ of p (ρ < 1 inside the tube) and its arc length, found by
  // projecting p onto the normal plane of the nearest centreline point. ρ = +inf when p projects
  // beyond an end of the centreline.
  double normalised_radius(const Eigen::Vector3d& p, double* s_out = nullptr) const;

 private:
  TubeSpec spec_;
  std::vector<double> s_;
  std::vector<Eigen::Vector3d> c_, t_;
  double length_ = 0.0;
  std::array<double, 6> cuts_{};
  int locate(double s) const;
};

// The synthetic anatomy (deterministic data, no randomness).
struct ArmGeometry {
  std::vector<TubeSpec> muscles;          // anconeus, biceps, brachialis, brachioradialis, triceps
  std::vector<Capsule> humerus, forearm;  // forearm capsules already in the reference pose
  Eigen::Vector3d hinge_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d hinge_axis = Eigen::Vector3d::UnitZ();
  double theta_ini_deg = 62.1;
  double forearm_mass_t = 1.534e-3;
  Eigen::Vector3d forearm_centre_of_mass = Eigen::Vector3d::Zero();
  double triceps_wrap_radius = 16.0;      // cylinder about the hinge axis the triceps wraps
  static ArmGeometry standard();
  // A forearm point given in the extended pose (θ = 0), moved to the reference pose.
  Eigen::Vector3d to_reference(const Eigen::Vector3d& extended) const;
};

// Tube mesh resolution: `rings` concentric rings in the section (6 rings² triangles), `layers`
// axial layers, shared among the five regions by length over local section size (at least one
// each). Tets = 18 rings² layers.
struct TubeResolution {
  int rings = 2, layers = 10;
  // The section polygon scaled by sqrt(π / its area), so that each section has the ellipse's area
  // (the belly: PCSA). Without it the polygon inscribed in the ellipse is 4.5 % smaller with 2
  // rings and 2 % with 3. Off by default: the measurements of docs/arm.md were made without it,
  // all but the DOE and calibration of examples/elbow/arm-doe150-exact.toml (Known problems 2).
  bool exact_area = false;
};
TubeResolution tube_resolution(const std::string& muscle, MeshLevel level);

// The mesh of one tube with regions "<name>.<part>" (indices 0..4 in the part order above) and
// node/face sets "<name>.origin", "<name>.insertion". Throws std::runtime_error if the sweep
// inverts an element (centreline curvature radius below the section size).
fe::Mesh mesh_tube(const Tube& tube, const TubeResolution& resolution);

// The five region part names, proximal to distal.
const std::array<std::string, 5>& region_parts();

}  // namespace prestretch::arm
