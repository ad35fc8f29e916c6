#pragma once
// Backend `arm`: the embedded FE elbow evaluates a design point (an, bi, ba, br, tr in
// [0.05, 0.45], paper Table 5) by the protocol LS-1 … LS-7 (fe_backend/arm/protocol.hpp).
// Options (the part after "arm:"), comma separated; parse_arm_backend_options' error lists them
// all, docs/arm.md "Command line and backend" explains each. The common ones:
//   coarse | medium | fine      mesh level (default coarse)
//   mesh=FILE.msh               a user's segmented mesh instead (fe_backend/arm/arm_model.hpp)
//   atol=X                      Newton absolute residual tolerance, N (default 0.02)
//   contact_k=X                 penalty stiffness of bone and muscle contact, N/mm per node (default 400)
//   no-contact, no-bands        switch the bone contact / the elastic bands off
//   exact-sections              section polygons scaled to the PCSA (built-in meshes only)
//   fibre-frame=mesh|unstretched the configuration of the fibre law's S^ff (fe::FibreStressFrame;
//                               default unstretched)
// e.g. "arm:coarse", "arm:medium,atol=0.015", "arm:mesh=my_arm.msh".
#include <memory>
#include <string>
#include <string_view>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/protocol.hpp"
#include "fe_backend/backend.hpp"

namespace prestretch::arm {

struct ArmBackendOptions {
  MeshLevel level = MeshLevel::coarse;
  bool exact_sections = false;      // ArmOptions::exact_sections (flag exact-sections)
  std::string mesh_file;            // non-empty: read_arm(mesh_file)
  ProtocolOptions protocol;
};

// Throws std::invalid_argument naming the bad option.
ArmBackendOptions parse_arm_backend_options(std::string_view options);

// The model the options name: read_arm(mesh_file), else build_arm at the level (with
// exact_sections). Throws std::invalid_argument for exact_sections with a mesh file and for a
// mesh file that lacks a group.
ArmModel load_arm(const ArmBackendOptions& options);

class ArmBackend final : public fe_backend::Backend {
 public:
  explicit ArmBackend(ArmBackendOptions options);   // builds (or reads) the arm once
  std::string name() const override;
  std::vector<doe::Variable> variables() const override;
  // theta_ls1, M_E, theta_ls3, theta_ex, theta_fl, flexion, extension, rom, r, F_<key>_ls4/_ls6.
  std::vector<std::string> responses() const override;
  // A point that does not converge is Status::failed with the step and the reason; per-step data
  // (θ, forces, Newton iterations, increments, penetration, wall time) go to diagnostics.
  fe_backend::Evaluation evaluate(const fe_backend::NamedValues& point) override;
  const ArmModel& model() const { return model_; }

 private:
  ArmBackendOptions options_;
  ArmModel model_;
};

std::unique_ptr<fe_backend::Backend> make_arm_backend(std::string_view options);

// The defaults of the arm's options changed once, at model revision 2: fibre-frame=unstretched
// (was mesh) and contact_k=400 (was 200) (docs/arm.md "The fibre law's frame"). The revision and
// the changed defaults that `options` relies on (does not set itself), e.g. "arm model revision
// 2: fibre-frame=unstretched (was mesh), contact_k=400 (was 200)"; "" when it sets them all, so
// its evaluations are those of every revision. A study's fingerprint holds it.
std::string arm_model_revision(std::string_view options);

}  // namespace prestretch::arm
