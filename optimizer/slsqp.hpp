#pragma once
// Calibration by SQP on a (meta)model: find the variables whose responses hit given target values.
//
// Objective (paper eq. 13, generalised to several targets): F(x) = Σ_k w_k |r_k(x) − r̃_k|.
// F is not differentiable at the optimum, so SLSQP (Kraft 1988, NLopt's NLOPT_LD_SLSQP) minimises
// the smooth G(x) = Σ_k w_k (r_k(x) − r̃_k)², which has the same minimisers when the targets can be
// met (and the weighted least-squares compromise otherwise); F is what is reported. Bounds are the
// variables' box; inequality constraints r_j(x) <= b or >= b are passed to SLSQP with their
// analytic gradients. The search runs in unit-cube coordinates (u = (x − lower)/(upper − lower)) so
// that variables of different units are equally scaled.
//
// Multistart: a seeded scrambled Sobol' sample of candidate points is evaluated; the best half of the
// starts are the best candidates (by F, infeasible ones last), the other half are spread out by
// greedy farthest-point selection among the candidates (space-filling). Local optima closer than
// distinct_distance (unit cube, Euclidean) are merged, keeping the lower objective.
//
// Near-optimal set: when there are more variables than targets the optimum is a manifold (paper,
// Fig. 9 discussion), so a second seeded Sobol' sample of the box is filtered to the feasible points
// with F < tolerance; their count, per-variable ranges and correlation matrix describe the manifold.
#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "doe/design.hpp"

namespace prestretch::optimizer {

struct Target {
  std::string response;
  double value = 0.0;
  double weight = 1.0;
};

enum class ConstraintKind { less_equal, greater_equal };

struct Constraint {
  std::string response;
  ConstraintKind kind = ConstraintKind::less_equal;
  double bound = 0.0;
};

// "y=0.519" or "y=0.519:2" (weight 2). Throws std::invalid_argument naming the text.
Target parse_target(std::string_view text);
// "y<=3", "y>=0.1". Throws std::invalid_argument naming the text.
Constraint parse_constraint(std::string_view text);

// The model: responses and their gradients at a physical point.
struct Problem {
  std::vector<doe::Variable> variables;  // names and the search box
  std::vector<std::string> responses;    // names of the rows evaluate() fills
  // values: one per response; jacobian (when not null): responses x variables, d r_k / d x_j in
  // physical units. Must not throw for points inside the box.
  std::function<void(const Eigen::VectorXd& x, Eigen::VectorXd& values, Eigen::MatrixXd* jacobian)> evaluate;
  // Optional: values at many points at once (n x d physical -> n x responses), used for the candidate
  // and near-optimal samples (one batch run of an external program instead of one run per point).
  std::function<Eigen::MatrixXd(const Eigen::MatrixXd& points)> evaluate_many;
};

struct OptimizeOptions {
  int starts = 8;                   // local SLSQP runs
  std::uint64_t seed = 1;           // candidate sample, space-filling starts, near-optimal sample
  double tolerance = 1e-3;          // near-optimal threshold on F (response units x weight)
  int max_evaluations = 1000;       // model evaluations per local run
  int candidate_samples = 0;        // 0: max(256, 64 d)
  int near_optimal_samples = 1 << 16;  // 0: no near-optimal analysis
  double xtol_rel = 1e-10;          // SLSQP stopping tolerances (unit-cube coordinates)
  double ftol_abs = 1e-16;          // on G (squared units)
  double constraint_tolerance = 1e-9;
  double distinct_distance = 1e-3;  // unit-cube distance under which two optima are the same
};

struct LocalOptimum {
  std::map<std::string, double> point;      // physical units
  std::map<std::string, double> responses;
  double objective = 0.0;                   // F
  double max_violation = 0.0;               // of the constraints (0 when feasible)
  bool feasible = true;
  int start = 0;                            // index of the start that found it
  int evaluations = 0;
  std::string stop_reason;                  // NLopt result
};

struct NearOptimalSet {
  int samples = 0;                          // points sampled
  int count = 0;                            // with F < tolerance (and feasible)
  double tolerance = 0.0;
  std::vector<std::string> names;
  Eigen::MatrixXd ranges;                   // d x 2 [lo, hi], physical units; NaN when count == 0
  Eigen::MatrixXd correlation;              // d x d Pearson; NaN when count < 3 or a variable is constant
  Eigen::MatrixXd points;                   // count x d, physical units
};

struct OptimizeSummary {
  std::vector<std::string> names;
  std::map<std::string, double> best;       // variable -> value
  std::map<std::string, double> best_responses;
  double objective = 0.0;                   // F at best
  bool feasible = true;
  std::vector<LocalOptimum> optima;         // distinct, best first
  NearOptimalSet near_optimal;
  std::vector<Target> targets;
  std::vector<Constraint> constraints;
  int starts = 0;
  long long evaluations = 0;                // model evaluations, all phases
  double seconds = 0.0;
  std::vector<std::string> warnings;

  // Keys: best, objective, feasible, best_responses, optima [{point, objective, responses, ...}],
  // near_optimal {count, samples, tolerance, names, ranges, correlation}, targets, constraints,
  // starts, evaluations, seconds, warnings.
  nlohmann::json to_json() const;
  std::string report() const;
};

// Weighted L1 objective F (eq. 13) of response values in Problem::responses order.
double objective(const Eigen::VectorXd& values, const std::vector<std::string>& responses,
                 const std::vector<Target>& targets);

// Throws std::invalid_argument for no targets, a target or constraint naming an unknown response
// (listing the known ones), a non-positive or non-finite weight, invalid variables or options.
OptimizeSummary optimize(const Problem& problem, const std::vector<Target>& targets,
                         const std::vector<Constraint>& constraints, const OptimizeOptions& options);

}  // namespace prestretch::optimizer
