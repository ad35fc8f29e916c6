#pragma once
// A fitted RBF metamodel as a backend (spec "model:FILE.json"): variables and bounds from the model
// file, one response (the model's). Points outside the bounds are extrapolated and flagged in
// diagnostics["extrapolated"].
#include <filesystem>

#include "fe_backend/backend.hpp"
#include "surrogate/rbf.hpp"

namespace prestretch::fe_backend {

class SurrogateBackend final : public Backend {
 public:
  // Throws std::runtime_error naming the file when it cannot be read or is not a model.
  explicit SurrogateBackend(const std::filesystem::path& model_file);
  SurrogateBackend(surrogate::RbfModel model, std::string label);
  std::string name() const override { return "model:" + label_; }
  std::vector<doe::Variable> variables() const override { return model_.variables(); }
  std::vector<std::string> responses() const override { return {model_.response()}; }
  Evaluation evaluate(const NamedValues& point) override;
  std::vector<Evaluation> evaluate_batch(const std::vector<NamedValues>& points) override;
  // For callers that need the analytic gradient (the optimizer).
  const surrogate::RbfModel& model() const { return model_; }

 private:
  surrogate::RbfModel model_;
  std::string label_;
};

}  // namespace prestretch::fe_backend
