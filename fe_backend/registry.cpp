#include "fe_backend/registry.hpp"

#include <stdexcept>
#include <string>

#include "fe_backend/analytic.hpp"
#include "fe_backend/arm/arm_backend.hpp"
#include "fe_backend/arm/line_of_action.hpp"
#include "fe_backend/batch_command.hpp"
#include "fe_backend/surrogate_backend.hpp"

namespace prestretch::fe_backend {

namespace {
constexpr const char* kValidSchemes =
    "valid backends: analytic:ishigami, analytic:sobol-g:a=A1,A2,..., analytic:friedman, "
    "analytic:elbow-line[:fibre-frame=mesh|unstretched], arm[:coarse|medium|fine[,OPTIONS]], model:FILE.json, batch:'PROGRAM ARGS {in} {out}', batch:sh:'SCRIPT {in} {out}'";
}

std::unique_ptr<Backend> make_backend(std::string_view spec) {
  const std::string s(spec);
  try {
    if (spec == "analytic:elbow-line") return std::make_unique<arm::LineOfActionBackend>();
    if (spec.starts_with("analytic:elbow-line:")) {
      const std::string_view option = spec.substr(20);
      if (!option.starts_with("fibre-frame="))
        throw std::invalid_argument("unknown option '" + std::string(option) +
                                    "' (analytic:elbow-line takes fibre-frame=mesh|unstretched)");
      const auto frame = fe::parse_fibre_frame(option.substr(12));
      if (!frame)
        throw std::invalid_argument("fibre-frame must be mesh or unstretched, not '" +
                                    std::string(option.substr(12)) + "'");
      return std::make_unique<arm::LineOfActionBackend>(*frame);
    }
    if (spec == "arm") return arm::make_arm_backend("");
    if (spec.starts_with("arm:")) return arm::make_arm_backend(spec.substr(4));
    if (spec.starts_with("analytic:")) return std::make_unique<AnalyticBackend>(parse_analytic_spec(spec.substr(9)));
    if (spec.starts_with("model:")) {
      const std::string file(spec.substr(6));
      if (file.empty()) throw std::invalid_argument("model: needs a model file (model:FILE.json)");
      return std::make_unique<SurrogateBackend>(file);
    }
    if (spec.starts_with("batch:")) return std::make_unique<BatchCommandBackend>(parse_batch_spec(spec.substr(6)));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("backend '" + s + "': " + e.what());
  } catch (const std::runtime_error& e) {
    throw std::invalid_argument("backend '" + s + "': " + e.what());
  }
  throw std::invalid_argument("unknown backend '" + s + "'; " + kValidSchemes);
}

std::string model_revision(std::string_view spec) {
  if (spec == "analytic:elbow-line") return "elbow-line model revision 2: fibre-frame=unstretched (was mesh)";
  if (spec == "arm") return arm::arm_model_revision("");
  if (spec.starts_with("arm:")) return arm::arm_model_revision(spec.substr(4));
  return "";
}

}  // namespace prestretch::fe_backend
