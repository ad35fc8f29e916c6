#pragma once
// A line-of-action elbow: the same fibre law, pre-stretch, moment arms and load-step protocol as
// the embedded FE arm (DESIGN.md "Plausibility"), with each muscle a 1-D fibre between its origin
// on the humerus and its insertion on the forearm, no matrix stiffness and no contact.
// It is the yardstick the 3-D model is checked against and a fast elbow-like backend.
//
// Frame: elbow-centred humerus frame, x anterior, y proximal (mm); the hinge axis is z.
// θ = 0 is full extension (forearm along −y), positive θ is flexion.
#include <array>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "fe_backend/backend.hpp"
#include "fe_backend/fe/material.hpp"

namespace prestretch::arm {

enum class MuscleRole { flexor, extensor };

struct LineMuscle {
  std::string name;               // e.g. "biceps"
  std::string key;                // design-variable name, e.g. "bi"
  MuscleRole role = MuscleRole::flexor;
  double pcsa_mm2 = 0.0;          // physiological cross-section (reference area of the fibre)
  double fibre_length_mm = 0.0;   // optimal fibre length; the tendon is taken rigid
  Eigen::Vector2d origin{0, 0};               // on the humerus
  Eigen::Vector2d insertion_extended{0, 0};   // on the forearm, position at θ = 0
  // > 0: the muscle wraps a cylinder of this radius about the hinge (triceps): its length grows
  // by radius·θ with flexion, a constant extensor moment arm.
  double wrap_radius_mm = 0.0;
};

struct ElbowGeometry {
  std::vector<LineMuscle> muscles;  // order: anconeus, biceps, brachialis, brachioradialis, triceps
  double forearm_mass_t = 1.534e-3;       // forearm + hand (OpenSim arm26)
  double forearm_com_mm = 181.5;          // centre of mass distal of the elbow
  double gravity_mm_s2 = 9810.0;          // humerus vertical, gravity along −y
  double theta_ini_deg = 62.1;            // paper Table 3
  double theta_min_deg = -10.0;           // hyperextension stop (paper Table 3, Θ* = −10°)
  double theta_max_deg = 150.0;           // flexion stop
  double stop_stiffness_Nmm_per_rad = 1e5;

  // The synthetic anatomy of DESIGN.md (arm26 origins, Pigeon et al. 1996 moment arms).
  static ElbowGeometry standard();
  // Tendon slack is ignored; L(θ) in mm and dL/dθ in mm/rad of muscle m.
  double length(std::size_t m, double theta_rad) const;
  double length_rate(std::size_t m, double theta_rad) const;
  // Flexion moment arm (mm), −dL/dθ: positive for flexors.
  double moment_arm(std::size_t m, double theta_rad) const { return -length_rate(m, theta_rad); }
};

struct StepState {
  std::string name;
  double theta_deg = 0.0;
  std::vector<double> muscle_force_N;   // per muscle, along its line of action
};

struct ProtocolResult {
  double theta_ini = 0, theta_ls1 = 0, elbow_moment_Nmm = 0, theta_ls3 = 0, theta_ex = 0, theta_fl = 0;
  double flexion = 0, extension = 0, rom = 0, r = 0;   // degrees; r dimensionless (eqs. 11-12)
  std::vector<StepState> steps;                        // LS-1 ... LS-6
  fe_backend::NamedValues responses() const;           // theta_*, flexion, extension, rom, r, M_E, F_<key>_ls4/_ls6
};

// Runs LS-1 ... LS-7 (DESIGN.md) for the muscle pre-stretches `prestretch` (one per muscle, in
// geometry order). Tendon pre-stretch does not enter: tendons are rigid in this model.
ProtocolResult run_protocol(const ElbowGeometry& geometry, const std::vector<double>& prestretch,
                            const fe::MaterialParameters& muscle = fe::MaterialParameters::muscle());

// Net elbow moment (N·mm, flexion positive) at θ for the given activations and loads.
double elbow_moment(const ElbowGeometry& geometry, const std::vector<double>& prestretch,
                    const fe::MaterialParameters& muscle, const std::vector<double>& activation,
                    double theta_rad, double applied_moment_Nmm, bool gravity);

// Backend "analytic:elbow-line": variables an, bi, ba, br, tr in [0.05, 0.45] (paper Table 5).
// It takes the fibre law in the fibre's unstretched frame, as the FE arm does by default since
// model revision 2; "analytic:elbow-line:fibre-frame=mesh" in the meshed one, the default before
// (fe::FibreStressFrame; docs/arm.md "The fibre law's frame").
class LineOfActionBackend final : public fe_backend::Backend {
 public:
  explicit LineOfActionBackend(fe::FibreStressFrame frame = fe::FibreStressFrame::unstretched);
  std::string name() const override;
  std::vector<doe::Variable> variables() const override;
  std::vector<std::string> responses() const override;
  fe_backend::Evaluation evaluate(const fe_backend::NamedValues& point) override;

 private:
  ElbowGeometry geometry_;
  fe::MaterialParameters muscle_;
};

}  // namespace prestretch::arm
