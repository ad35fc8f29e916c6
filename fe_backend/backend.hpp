#pragma once
// The one interface with several implementations: something that evaluates a design point.
// Implementations: analytic test functions, a fitted surrogate (model:), a batch command,
// a per-point external solver command, and the embedded FE elbow model (arm).
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "doe/design.hpp"

namespace prestretch::fe_backend {

using NamedValues = std::map<std::string, double>;

enum class Status { ok, failed };

struct Evaluation {
  Status status = Status::ok;
  NamedValues responses;
  std::string message;           // why it failed, empty when ok
  nlohmann::json diagnostics;    // backend specific (iterations, per-step data, work dir, ...)
  double wall_seconds = 0.0;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;
  // Variables with the backend's own bounds where it defines them (analytic functions, the arm);
  // empty when the caller defines them (external programs).
  virtual std::vector<doe::Variable> variables() const { return {}; }
  // Names of the responses it returns; empty when only known after a run.
  virtual std::vector<std::string> responses() const = 0;
  // Never throws for a failure of the model itself: returns Status::failed with the reason.
  virtual Evaluation evaluate(const NamedValues& point) = 0;
  // Default: one evaluate() per point. Batch backends run all points in one go.
  virtual std::vector<Evaluation> evaluate_batch(const std::vector<NamedValues>& points);
};

// make_backend(spec), which maps a spec string to any of these, is in fe_backend/registry.hpp
// (library prestretch::backends, which also knows the elbow models).

}  // namespace prestretch::fe_backend
