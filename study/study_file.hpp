#pragma once
// The study file (TOML): what to evaluate, with which backend, and what to do with the results.
// Every key is documented in docs/study.md. Unknown keys, wrong types and inconsistent values are
// errors "FILE:LINE:COLUMN: message" (StudyFileError), raised before anything is evaluated.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "doe/design.hpp"
#include "fe_backend/command.hpp"

namespace prestretch::study {

struct StudyFileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct DoeSpec {
  std::string method = "maximin-lhs";  // doe::parse_method: maximin-lhs, lhs, sobol, halton, full-factorial
  int points = 0;               // new points to generate (in addition to an augmented design)
  std::uint64_t seed = 1;
  // An existing design (CSV with one column per variable; response columns, when present, are
  // imported as finished evaluations). The new points fill the space around it.
  std::filesystem::path augment;
};

struct BackendSpec {
  std::string type;  // analytic | command | batch | model | arm
  std::string spec;  // for analytic/batch/model/arm: the make_backend() spec string
  fe_backend::CommandOptions command;  // for type = "command"
  double sleep_seconds = 0.0;  // test aid: an extra pause per evaluation (slow analytic studies)
};

struct Target {
  std::string response;
  double value = 0.0;
  double weight = 1.0;
};

struct Constraint {
  std::string response;
  std::optional<double> lower, upper;
};

struct SurrogateSpec {
  bool anisotropic = false;   // per-variable length scales chosen by LOO
  bool smoothing = false;     // ridge term chosen by LOO/GCV (noisy responses)
};

struct SobolSpec {
  bool enabled = true;
  int samples = 8192;       // base sample size N (cost N (d + 2) metamodel evaluations)
  int bootstrap = 200;
  double confidence = 0.95;
  std::uint64_t seed = 2;
};

struct OptimizerSpec {
  int starts = 8;             // multistart count (best DOE points + space-filling starts)
  std::uint64_t seed = 3;
  double near_optimal = 0.0;  // F below which a point is near-optimal; 0: the verification tolerance
  int near_optimal_samples = 4000;
};

struct VerificationSpec {
  double tolerance = 0.01;  // F_FM accepted as verified
  int budget = 5;           // at most this many infill evaluations
  int rerun_closest = 3;    // sampled points nearest the optimum rerun with the backend
};

struct RunSpec {
  int jobs = 0;          // 0: the number of cores
  int max_attempts = 2;  // attempts per point before it stays failed
};

struct StudyDefinition {
  std::filesystem::path file;        // the study file, absolute
  std::string name;
  std::filesystem::path output;      // absolute
  std::vector<doe::Variable> variables;
  std::vector<std::string> responses;
  DoeSpec doe;
  BackendSpec backend;
  std::vector<Target> targets;
  std::vector<Constraint> constraints;
  SurrogateSpec surrogate;
  SobolSpec sobol;
  OptimizerSpec optimizer;
  VerificationSpec verification;
  RunSpec run;

  // What decides the evaluations (variables, responses, DOE, backend): two study files with the
  // same fingerprint may share an output database. Analysis options are not part of it, so the
  // report can be rebuilt with other Sobol/optimizer settings.
  nlohmann::json identity() const;
  std::string fingerprint() const;  // 16 hex digits, FNV-1a 64 of identity().dump()
  nlohmann::json to_json() const;
};

// The analysis part of a definition back from to_json() (what `study report DIR` needs).
StudyDefinition definition_from_json(const nlohmann::json& j);

// Throws StudyFileError "FILE:LINE:COL: ..." (TOML syntax, unknown key, wrong type, bad value).
StudyDefinition load_study(const std::filesystem::path& file);
// Same, from text; relative paths are resolved against base_dir.
StudyDefinition parse_study(const std::string& text, const std::filesystem::path& source_name,
                            const std::filesystem::path& base_dir);

}  // namespace prestretch::study
