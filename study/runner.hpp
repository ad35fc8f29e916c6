#pragma once
// Running a study: the design goes into the database once, then every pending point is evaluated
// by N worker threads, each with its own Backend instance, and committed as it completes. A rerun
// resumes: done points are never recomputed, points left "running" by a killed run are redone,
// failed points are retried while they have attempts left (run.max_attempts); with
// RunOptions::retry_failed a point that has used them all gets run.max_attempts more.
//
// After the evaluations (unless RunOptions::analysis is false) the verification loop runs
// (study/analysis.hpp): fit, optimize on the metamodel, evaluate the optimum with the backend,
// infill while F_FM > tolerance within the budget; then the sampled points closest to the optimum
// are rerun, and the report is written (study/report.hpp). Every evaluation of that loop is a
// point of the database too, so a killed study resumes inside the loop with the same results.
#include <functional>
#include <map>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "fe_backend/backend.hpp"
#include "study/store.hpp"
#include "study/study_file.hpp"

namespace prestretch::study {

class Cluster;  // study/distributed.hpp

struct RunOptions {
  int jobs = 0;            // 0: study file's run.jobs, then the number of cores
  bool analysis = true;    // fit, optimize, verify, report after the evaluations
  int progress = -1;       // -1: a live bar when stderr is a terminal, else log lines; 0: quiet; 1: log lines
  std::ostream* log = nullptr;  // where progress goes (default std::cerr)
  // Set by run_study under mpirun: evaluations go to the worker ranks instead of local threads.
  Cluster* cluster = nullptr;
  // Failed points with no attempts left get run.max_attempts more (after the backend or its
  // options have changed). The attempts already made stay counted.
  bool retry_failed = false;
};

struct EvaluationSummary {
  int evaluated = 0;  // evaluations run now (including retries)
  int done = 0, failed = 0;
  double seconds = 0.0;
};

struct RunSummary {
  std::string name;          // the study's name ([study].name)
  std::string fingerprint;
  int total = 0, done = 0, failed = 0, pending = 0;
  int interrupted = 0;  // points reset from running to pending at the start
  int evaluated = 0;    // evaluations this run
  int jobs = 1;        // local worker threads, or MPI worker ranks
  int ranks = 1;       // MPI ranks (1: a local run)
  bool worker = false; // this process was an MPI worker rank (rank > 0): it holds no results
  double seconds = 0.0;
  std::vector<std::string> warnings;
  std::string report() const;
  nlohmann::json to_json() const;
};

// The study with what the backend defines filled in (variables and responses when the file
// leaves them out); the backend is constructed once here so that a missing executable, a bad
// spec or bad variables fail before any evaluation.
struct PreparedStudy {
  StudyDefinition definition;
  std::function<std::unique_ptr<fe_backend::Backend>()> make_backend;
};
PreparedStudy prepare(const StudyDefinition& definition);

// Evaluates the points of these ids (pending or retryable) with `jobs` workers.
EvaluationSummary evaluate_points(Store& store, const PreparedStudy& study, const std::vector<std::int64_t>& ids,
                                  int jobs, const RunOptions& options);

// How many attempts a point may have used when its next one ends: run.max_attempts, or that
// many more than it has used when retry_failed reopens a point that failed for good.
int attempt_limit(const PointRecord& point, int max_attempts, bool retry_failed);

// Whether the point is to be evaluated: pending, left running by a killed run, or failed with
// attempts left under attempt_limit.
bool runnable(const PointRecord& point, int max_attempts, bool retry_failed = false);

// Ids of the points to evaluate (runnable, above).
std::vector<std::int64_t> runnable_ids(const Store& store, int max_attempts, bool retry_failed = false);

// The whole `prestretch study run`. Throws (before any evaluation) on a bad study, an output dir
// that cannot be written, a database of another study or a locked one.
RunSummary run_study(const StudyDefinition& definition, const RunOptions& options = {});

struct StatusSummary {
  std::string fingerprint, name;
  int total = 0, pending = 0, running = 0, done = 0, failed = 0;
  std::map<std::string, int> by_stage;
  double mean_seconds = 0.0, median_seconds = 0.0, total_seconds = 0.0;  // of finished points
  std::vector<std::pair<std::int64_t, std::string>> failures;  // id, message
  std::string report() const;
  nlohmann::json to_json() const;
};
StatusSummary study_status(const std::filesystem::path& output_dir);

}  // namespace prestretch::study
