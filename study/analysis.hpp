#pragma once
// After the evaluations: the metamodel of every response (Hardy multiquadric RBF), its accuracy
// and the FE-vs-surrogate data (paper Fig. 5), Sobol indices with bootstrap CIs (Fig. 6), SLSQP
// on the metamodel toward the targets (eq. 13), and the verification loop of paper Table 6:
// evaluate the metamodel optimum with the backend (F_SM vs F_FM); while F_FM > tolerance, add
// that point to the training set, refit and re-optimize (sequential infill) within the budget.
// Finally the sampled points closest to the optimum are rerun (the paper's hand-picked DPs).
//
// Every backend evaluation of the loop is a point of the database (stage "verify" with the
// iteration number, stage "rerun" with the rank), and the loop is deterministic given the
// database, so a killed study resumes inside the loop and ends with the same numbers.
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "optimizer/slsqp.hpp"
#include "sensitivity/sobol.hpp"
#include "study/runner.hpp"
#include "surrogate/rbf.hpp"

namespace prestretch::study {

struct ResponseFit {
  std::string response;
  surrogate::RbfModel model;
  surrogate::AccuracyReport accuracy;
  std::vector<std::int64_t> point_ids;  // the training points, in the order of accuracy.observed
};

struct VerificationStep {
  int iteration = 0;
  std::int64_t point_id = 0;
  fe_backend::NamedValues point, predicted, actual;
  double f_sm = 0.0;  // objective on the metamodel at its optimum
  double f_fm = 0.0;  // objective of the backend's responses there (NaN when it failed)
  std::string status;  // done | failed | pending
  bool verified = false;
};

struct RerunPoint {
  int rank = 0;
  std::int64_t source_id = 0, rerun_id = 0;
  double distance = 0.0;  // to the optimum, unit cube
  fe_backend::NamedValues point, original, rerun, predicted;
  double f_original = 0.0, f_rerun = 0.0;
  std::string status;
};

// A response over the design points (stages doe and import) that are done: where the target
// lies within what the design reached (the paper's r̃ should lie inside r's range with room on
// both sides).
struct ResponseRange {
  std::string response;
  int points = 0;
  double min = 0.0, median = 0.0, max = 0.0;   // the median of an even count: the mean of the middle two
  std::optional<double> target;                 // [targets] value of this response, if any
  int below = 0, above = 0;                     // points below / above the target
};

struct Analysis {
  std::vector<std::string> variables, responses;
  int training_points = 0, failed_points = 0;
  std::vector<ResponseFit> fits;
  std::vector<ResponseRange> ranges;   // per response, in the order of responses
  std::map<std::string, sensitivity::SobolIndices> sobol;
  std::optional<optimizer::OptimizeSummary> optimum;
  std::vector<VerificationStep> verification;
  std::vector<RerunPoint> reruns;
  bool verified = false;
  int evaluated = 0;  // backend evaluations this call
  std::vector<std::string> warnings;

  const ResponseFit* fit(const std::string& response) const;
  nlohmann::json to_json() const;
  std::string report() const;
};

// The ranges of `responses` over the done design points (stages doe and import), with the
// counts below and above each response's target.
std::vector<ResponseRange> response_ranges(const std::vector<PointRecord>& points, const StudyDefinition& def);

// The done points the metamodels are trained on (stages doe, import, verify), without duplicates.
std::vector<PointRecord> training_points(const std::vector<PointRecord>& points, const std::vector<doe::Variable>& vars);

// Fits every response on the training points; a response that cannot be fitted gets a warning.
std::vector<ResponseFit> fit_responses(const StudyDefinition& def, const std::vector<PointRecord>& training,
                                       std::vector<std::string>& warnings);

// SLSQP on the metamodels toward the targets; nullopt without targets or a fit they need.
std::optional<optimizer::OptimizeSummary> optimize_on(const StudyDefinition& def, const std::vector<ResponseFit>& fits,
                                                      const std::vector<PointRecord>& training,
                                                      std::vector<std::string>& warnings);

// The verification loop and the reruns (evaluating with the backend), then the final analysis and
// the report in the output dir.
Analysis run_verification(Store& store, const PreparedStudy& study, int jobs, const RunOptions& options);

// The final analysis from what the database holds, without evaluating anything.
Analysis assemble(const Store& store, const StudyDefinition& def);

}  // namespace prestretch::study
