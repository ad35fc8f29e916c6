#pragma once
// Analytic test functions with known Sobol indices, as backends (spec "analytic:NAME[:...]").
// Each declares variables x1..xd with its own bounds and the single response "y".
//   ishigami            f = sin x1 + a sin² x2 + b x3⁴ sin x1, a = 7, b = 0.1, x ∈ [−π, π]³
//                       (Ishigami & Homma 1990)
//   sobol-g:a=a1,a2,... g = Π (|4 x_i − 2| + a_i) / (1 + a_i), x ∈ [0, 1]^d (Saltelli & Sobol' 1995)
//   friedman            y = 10 sin(π x1 x2) + 20 (x3 − 0.5)² + 10 x4 + 5 x5, x ∈ [0, 1]^5
//                       (Friedman 1991, test function #1, without noise)
// The reference indices below are computed from closed forms (Ishigami, G) or from Gauss–Legendre
// quadrature of the closed-form conditional expectations (Friedman), independently of any sampling.
#include <Eigen/Dense>
#include <string>
#include <vector>

#include "fe_backend/backend.hpp"

namespace prestretch::fe_backend {

enum class AnalyticFunction { ishigami, sobol_g, friedman };

struct AnalyticSpec {
  AnalyticFunction function = AnalyticFunction::ishigami;
  double a = 7.0, b = 0.1;        // Ishigami parameters
  std::vector<double> g_a;        // Sobol G coefficients, one per variable (a_i ≥ 0)
};

// Parses the part after "analytic:" ("ishigami", "sobol-g:a=0,1,4.5", "friedman").
// Throws std::invalid_argument listing the valid names.
AnalyticSpec parse_analytic_spec(std::string_view text);

// Reference first-order and total indices, one entry per variable.
struct ReferenceIndices {
  Eigen::VectorXd first, total;
  double variance = 0.0;  // total variance of the output over the box
};
ReferenceIndices ishigami_indices(double a = 7.0, double b = 0.1);
ReferenceIndices sobol_g_indices(const std::vector<double>& a);
ReferenceIndices friedman_indices();
ReferenceIndices reference_indices(const AnalyticSpec& spec);

class AnalyticBackend final : public Backend {
 public:
  explicit AnalyticBackend(AnalyticSpec spec);
  std::string name() const override;
  std::vector<doe::Variable> variables() const override;
  std::vector<std::string> responses() const override { return {"y"}; }
  // Failed (not thrown) when a variable x1..xd is missing or a value is not finite.
  Evaluation evaluate(const NamedValues& point) override;

  int dimensions() const;
  const AnalyticSpec& spec() const { return spec_; }
  // Value and analytic gradient at a physical point (size dimensions()).
  double value(const Eigen::VectorXd& x) const;
  Eigen::VectorXd gradient(const Eigen::VectorXd& x) const;

 private:
  AnalyticSpec spec_;
};

}  // namespace prestretch::fe_backend
