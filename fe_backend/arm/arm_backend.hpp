#pragma once
// Backend `arm`: the embedded FE elbow evaluates a design point (an, bi, ba, br, tr in
// [0.05, 0.45], paper Table 5) by the protocol LS-1 … LS-7 (fe_backend/arm/protocol.hpp).
// Options (the part after "arm:"), comma separated:
//   coarse | medium | fine      mesh level (default coarse)
//   mesh=FILE.msh               a user's segmented mesh instead (fe_backend/arm/arm_model.hpp)
//   rtol=X                      Newton relative residual tolerance (default 1e-8)
//   increments=N                initial increments per load step (default 4)
//   contact_k=X                 penalty stiffness of bone contact, N/mm per node (default 100)
//   no-contact, no-bands        switch the bone contact / the elastic bands off
// e.g. "arm:coarse", "arm:medium,rtol=1e-7", "arm:mesh=my_arm.msh".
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

}  // namespace prestretch::arm
