#include "study/runner.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <sstream>
#include <thread>

#include "doe/sampling.hpp"
#include "doe/table.hpp"
#include "fe_backend/command.hpp"
#include "fe_backend/registry.hpp"
#include "study/analysis.hpp"
#include "study/distributed.hpp"
#include <deque>
#include <optional>

namespace prestretch::study {
namespace fs = std::filesystem;
using fe_backend::Backend;
using fe_backend::Evaluation;
using fe_backend::NamedValues;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string format_duration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "--";
  if (s < 60) std::snprintf(buf, sizeof buf, "%.0fs", s);
  else if (s < 3600) std::snprintf(buf, sizeof buf, "%dm%02ds", int(s) / 60, int(s) % 60);
  else std::snprintf(buf, sizeof buf, "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  return buf;
}

// Progress of one batch of evaluations: a redrawn bar on a terminal, one line per point otherwise.
class Progress {
 public:
  Progress(int total, int mode, std::ostream& out) : total_(total), out_(out) {
    tty_ = mode < 0 ? isatty(STDERR_FILENO) != 0 && &out == &std::cerr : false;
    quiet_ = mode == 0;
  }
  void finished(std::int64_t id, const Evaluation& ev, int attempt, bool final_attempt) {
    std::lock_guard lock(mutex_);
    const bool ok = ev.status == fe_backend::Status::ok;
    if (ok) ++done_;
    else if (final_attempt) ++failed_;
    if (quiet_) return;
    const double elapsed = seconds_since(t0_);
    const int finished = done_ + failed_;
    const double rate = finished > 0 ? finished / elapsed : 0.0;
    const double eta = rate > 0 ? (total_ - finished) / rate : NAN;
    if (tty_) {
      const int width = 30, filled = total_ > 0 ? width * finished / total_ : width;
      out_ << "\r[" << std::string(filled, '#') << std::string(width - filled, '-') << "] " << done_ << " done, "
           << failed_ << " failed / " << total_ << "  " << std::fixed;
      out_.precision(2);
      out_ << rate << " pt/s  ETA " << format_duration(eta) << "   " << std::flush;
      out_.unsetf(std::ios::floatfield);
      if (finished == total_) out_ << "\n";
    } else {
      out_ << "point " << id << (ok ? " done" : (final_attempt ? " failed" : " failed (will retry)"));
      if (!ok) out_ << " [attempt " << attempt << "]: " << ev.message;
      char buf[64];
      std::snprintf(buf, sizeof buf, " in %.3g s (%d/%d)", ev.wall_seconds, finished, total_);
      out_ << buf << "\n" << std::flush;
    }
  }

 private:
  int total_, done_ = 0, failed_ = 0;
  bool tty_ = false, quiet_ = false;
  std::ostream& out_;
  std::mutex mutex_;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
};

// One `study run` at a time per output dir: an exclusive flock held for the whole run.
class DirLock {
 public:
  explicit DirLock(const fs::path& dir) {
    const fs::path path = dir / "study.lock";
    fd_ = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw StoreError(path.string() + ": cannot create the lock file (is the output dir writable?)");
    if (flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      close(fd_);
      throw StoreError(dir.string() + ": another `prestretch study run` is using this output dir");
    }
  }
  ~DirLock() {
    if (fd_ >= 0) close(fd_);
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_ = -1;
};

// A backend that pauses before each evaluation (backend.sleep): lets tests interrupt a study of
// an instantaneous analytic function at random moments.
class SlowBackend final : public Backend {
 public:
  SlowBackend(std::unique_ptr<Backend> inner, double seconds) : inner_(std::move(inner)), seconds_(seconds) {}
  std::string name() const override { return inner_->name(); }
  std::vector<doe::Variable> variables() const override { return inner_->variables(); }
  std::vector<std::string> responses() const override { return inner_->responses(); }
  Evaluation evaluate(const NamedValues& point) override {
    const auto t0 = std::chrono::steady_clock::now();
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds_));
    Evaluation ev = inner_->evaluate(point);
    ev.wall_seconds = seconds_since(t0);
    return ev;
  }
  std::vector<Evaluation> evaluate_batch(const std::vector<NamedValues>& points) override {
    std::vector<Evaluation> out;
    for (const auto& p : points) out.push_back(evaluate(p));
    return out;
  }

 private:
  std::unique_ptr<Backend> inner_;
  double seconds_;
};

NamedValues row_values(const Eigen::MatrixXd& design, Eigen::Index row, const std::vector<doe::Variable>& vars) {
  NamedValues v;
  for (std::size_t j = 0; j < vars.size(); ++j) v[vars[j].name] = design(row, static_cast<Eigen::Index>(j));
  return v;
}

// The rows of doe.augment: the table as read, and its variables in physical units.
struct AugmentRows {
  doe::Table table;
  Eigen::MatrixXd x;
};

// Reads doe.augment and checks it against the bounds (naming file and row).
AugmentRows read_augment(const StudyDefinition& def) {
  const auto& vars = def.variables;
  auto table = doe::read_csv(def.doe.augment);
  Eigen::MatrixXd x = table.select(doe::names(vars));
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (std::size_t j = 0; j < vars.size(); ++j) {
      const double v = x(i, static_cast<Eigen::Index>(j));
      if (v < vars[j].lower || v > vars[j].upper)
        throw std::invalid_argument(def.doe.augment.string() + ": row " + std::to_string(i + 1) + ", column " +
                                    vars[j].name + " = " + fe_backend::format_full_precision(v) +
                                    " is outside the variable's bounds");
    }
  return {std::move(table), std::move(x)};
}

// Puts the design into an empty database (the DOE, and an augmented design's rows, read once by
// the caller before the output dir was touched).
void insert_design(Store& store, const StudyDefinition& def, const std::optional<AugmentRows>& augment) {
  const auto points = store.points();
  const bool have_doe = std::any_of(points.begin(), points.end(), [](const auto& p) { return p.stage == "doe"; });
  const bool have_import = std::any_of(points.begin(), points.end(), [](const auto& p) { return p.stage == "import"; });
  const auto& vars = def.variables;
  const int d = static_cast<int>(vars.size());
  doe::Options opt;
  opt.method = doe::parse_method(def.doe.method);
  opt.points = def.doe.points;
  opt.seed = def.doe.seed;
  // A generous wall-clock cap so that the iteration budget ends the optimization: the design is
  // then the same on any machine load (doe::Options::time_limit_seconds).
  opt.time_limit_seconds = 600;
  Eigen::MatrixXd existing_unit(0, d);
  if (augment) {
    const auto& [table, x] = *augment;
    existing_unit = doe::to_unit(x, vars);
    if (!have_import) {
      const bool has_all = std::all_of(def.responses.begin(), def.responses.end(),
                                       [&](const std::string& r) { return table.has_column(r); });
      std::vector<NamedValues> rows, responses;
      for (Eigen::Index i = 0; i < x.rows(); ++i) {
        rows.push_back(row_values(x, i, vars));
        if (has_all) {
          NamedValues resp;
          for (const auto& r : def.responses) resp[r] = table.values(i, table.column(r));
          responses.push_back(resp);
        }
      }
      // One transaction either way: a kill never leaves half an import behind.
      if (has_all) store.add_done("import", rows, responses);
      else store.add_points("import", rows);
    }
  }
  if (have_doe || def.doe.points == 0) return;
  Eigen::MatrixXd unit;
  if (existing_unit.rows() > 0) {
    if (opt.method != doe::Method::maximin_lhs && opt.method != doe::Method::lhs)
      throw std::invalid_argument("doe.augment needs method maximin-lhs or lhs");
    const Eigen::MatrixXd all = doe::augment(existing_unit, opt);
    unit = all.bottomRows(all.rows() - existing_unit.rows());
  } else {
    unit = doe::generate(d, opt);
  }
  const Eigen::MatrixXd physical = doe::to_physical(unit, vars);
  std::vector<NamedValues> rows;
  for (Eigen::Index i = 0; i < physical.rows(); ++i) rows.push_back(row_values(physical, i, vars));
  store.add_points("doe", rows);
}

}  // namespace

PreparedStudy prepare(const StudyDefinition& definition) {
  PreparedStudy out;
  out.definition = definition;
  const auto& b = definition.backend;
  if (b.type == "command") {
    const auto options = b.command;
    fe_backend::CommandBackend probe(options);  // throws for a missing executable or template
    out.make_backend = [options]() -> std::unique_ptr<Backend> {
      return std::make_unique<fe_backend::CommandBackend>(options);
    };
  } else {
    const std::string spec = b.spec;
    fe_backend::make_backend(spec);  // throws for an unknown or malformed spec
    out.make_backend = [spec]() { return fe_backend::make_backend(spec); };
  }
  if (b.sleep_seconds > 0) {
    auto inner = out.make_backend;
    const double s = b.sleep_seconds;
    out.make_backend = [inner, s]() -> std::unique_ptr<Backend> { return std::make_unique<SlowBackend>(inner(), s); };
  }
  const auto backend = out.make_backend();
  auto& def = out.definition;
  if (def.variables.empty()) def.variables = backend->variables();
  if (def.variables.empty()) throw std::invalid_argument(definition.file.string() + ": no [variables] given and the backend defines none");
  doe::validate(def.variables);
  if (def.responses.empty()) def.responses = backend->responses();
  if (def.responses.empty()) throw std::invalid_argument(definition.file.string() + ": no study.responses given and the backend names none");
  // A backend that defines its variables (analytic functions, the arm) needs every one of them.
  for (const auto& v : backend->variables())
    if (std::none_of(def.variables.begin(), def.variables.end(), [&](const doe::Variable& w) { return w.name == v.name; }))
      throw std::invalid_argument(definition.file.string() + ": the " + backend->name() + " backend needs variable '" +
                                  v.name + "', which [variables] does not define");
  const auto known = backend->responses();
  for (const auto& r : def.responses)
    if (!known.empty() && std::find(known.begin(), known.end(), r) == known.end())
      throw std::invalid_argument(definition.file.string() + ": response '" + r + "' is not one the " + backend->name() +
                                  " backend returns");
  for (const auto& t : def.targets)
    if (std::find(def.responses.begin(), def.responses.end(), t.response) == def.responses.end())
      throw std::invalid_argument(definition.file.string() + ": target '" + t.response + "' is not a response");
  return out;
}

EvaluationSummary evaluate_points(Store& store, const PreparedStudy& study, const std::vector<std::int64_t>& ids,
                                  int jobs, const RunOptions& options) {
  EvaluationSummary summary;
  if (ids.empty()) return summary;
  const auto t0 = std::chrono::steady_clock::now();
  std::ostream& log = options.log ? *options.log : std::cerr;
  Progress progress(static_cast<int>(ids.size()), options.progress, log);
  const std::string host = hostname();
  const int max_attempts = std::max(1, study.definition.run.max_attempts);
  std::atomic<std::size_t> next{0};
  std::atomic<int> evaluated{0}, done{0}, failed{0};
  std::mutex error_mutex;
  std::string error;
  auto check_responses = [&](Evaluation& ev) {
    for (const auto& r : study.definition.responses)
      if (ev.status == fe_backend::Status::ok && (!ev.responses.count(r) || !std::isfinite(ev.responses.at(r)))) {
        ev.status = fe_backend::Status::failed;
        ev.message = "response '" + r + "' missing or not finite";
      }
  };
  if (options.cluster && options.cluster->distributed()) {
    // Rank 0 hands out one point per idle worker rank and commits each result as it arrives.
    struct Item {
      std::int64_t id;
      NamedValues values;
      int attempts, limit;
    };
    std::deque<Item> queue;
    for (const auto id : ids)
      if (const auto rec = store.point(id))
        queue.push_back({rec->id, rec->values, rec->attempts, attempt_limit(*rec, max_attempts, options.retry_failed)});
    std::vector<int> idle;
    for (int w = options.cluster->size() - 1; w >= 1; --w) idle.push_back(w);
    std::map<std::int64_t, Item> in_flight;
    while (!queue.empty() || !in_flight.empty()) {
      while (!idle.empty() && !queue.empty()) {
        Item item = queue.front();
        queue.pop_front();
        const int w = idle.back();
        idle.pop_back();
        store.mark_running(item.id, host + "/rank" + std::to_string(w));
        options.cluster->send_point(w, item.id, item.values);
        in_flight.emplace(item.id, item);
      }
      auto result = options.cluster->receive_result();
      idle.push_back(result.worker);
      auto it = in_flight.find(result.id);
      if (it == in_flight.end()) continue;
      Item item = it->second;
      in_flight.erase(it);
      ++item.attempts;
      check_responses(result.evaluation);
      store.finish(item.id, result.evaluation, result.host);
      ++evaluated;
      const bool ok = result.evaluation.status == fe_backend::Status::ok;
      const bool last = ok || item.attempts >= item.limit;
      progress.finished(item.id, result.evaluation, item.attempts, last);
      if (ok) ++done;
      else if (last) ++failed;
      else queue.push_back(item);
    }
    summary.evaluated = evaluated;
    summary.done = done;
    summary.failed = failed;
    summary.seconds = seconds_since(t0);
    return summary;
  }
  auto work = [&]() {
    try {
      auto backend = study.make_backend();
      for (;;) {
        const std::size_t i = next++;
        if (i >= ids.size()) return;
        const auto rec = store.point(ids[i]);
        if (!rec) continue;
        int attempt = rec->attempts;
        const int limit = attempt_limit(*rec, max_attempts, options.retry_failed);
        for (;;) {
          store.mark_running(rec->id, host);
          ++attempt;
          Evaluation ev;
          try {
            ev = backend->evaluate(rec->values);
          } catch (const std::exception& e) {  // backends should not throw; record it if one does
            ev.status = fe_backend::Status::failed;
            ev.message = std::string("backend threw: ") + e.what();
          }
          check_responses(ev);
          store.finish(rec->id, ev, host);
          ++evaluated;
          const bool ok = ev.status == fe_backend::Status::ok;
          const bool last = ok || attempt >= limit;
          progress.finished(rec->id, ev, attempt, last);
          if (ok) ++done;
          if (last) {
            if (!ok) ++failed;
            break;
          }
        }
      }
    } catch (const std::exception& e) {
      std::lock_guard lock(error_mutex);
      if (error.empty()) error = e.what();
      next = ids.size();  // the others stop after their current point
    }
  };
  const int workers = std::max(1, std::min<int>(jobs, static_cast<int>(ids.size())));
  std::vector<std::thread> threads;
  for (int k = 1; k < workers; ++k) threads.emplace_back(work);
  work();
  for (auto& t : threads) t.join();
  if (!error.empty()) throw std::runtime_error(error);
  summary.evaluated = evaluated;
  summary.done = done;
  summary.failed = failed;
  summary.seconds = seconds_since(t0);
  return summary;
}

int attempt_limit(const PointRecord& point, int max_attempts, bool retry_failed) {
  max_attempts = std::max(1, max_attempts);
  if (retry_failed && point.status == PointStatus::failed && point.attempts >= max_attempts)
    return point.attempts + max_attempts;
  return max_attempts;
}

bool runnable(const PointRecord& point, int max_attempts, bool retry_failed) {
  if (point.status == PointStatus::pending || point.status == PointStatus::running) return true;
  return point.status == PointStatus::failed && point.attempts < attempt_limit(point, max_attempts, retry_failed);
}

std::vector<std::int64_t> runnable_ids(const Store& store, int max_attempts, bool retry_failed) {
  std::vector<std::int64_t> ids;
  for (const auto& p : store.points())
    if (runnable(p, max_attempts, retry_failed)) ids.push_back(p.id);
  return ids;
}

RunSummary run_study(const StudyDefinition& definition, const RunOptions& run_options) {
  const auto t0 = std::chrono::steady_clock::now();
  // Under mpirun: ranks > 0 only evaluate what rank 0 sends them; the destructor of the cluster
  // (also on an exception of rank 0) stops them and finalizes MPI.
  const auto cluster = Cluster::join();
  if (cluster->rank() > 0) {
    RunSummary worker;
    worker.worker = true;
    worker.ranks = cluster->size();
    std::function<std::unique_ptr<Backend>()> make;
    try {
      make = prepare(definition).make_backend;
    } catch (const std::exception& e) {
      const std::string msg = e.what();
      make = [msg]() -> std::unique_ptr<Backend> { throw std::runtime_error(msg); };
    }
    cluster->serve(make);
    return worker;
  }
  RunOptions options = run_options;
  if (cluster->distributed()) options.cluster = cluster.get();
  const PreparedStudy study = prepare(definition);
  const auto& def = study.definition;
  std::optional<AugmentRows> augment;   // a bad design file fails before the output dir is touched
  if (!def.doe.augment.empty()) augment = read_augment(def);
  std::error_code ec;
  fs::create_directories(def.output, ec);
  if (ec || !fs::is_directory(def.output))
    throw StoreError(def.output.string() + ": cannot create the output dir" + (ec ? ": " + ec.message() : ""));
  if (access(def.output.c_str(), W_OK) != 0) throw StoreError(def.output.string() + ": the output dir is not writable");
  DirLock lock(def.output);
  Store store = Store::open(def.output, def.fingerprint(), def.to_json());
  store.set_meta("definition", def.to_json());

  RunSummary summary;
  summary.name = def.name;
  summary.fingerprint = def.fingerprint();
  summary.interrupted = store.reset_running();
  insert_design(store, def, augment);
  int jobs = options.jobs > 0 ? options.jobs : def.run.jobs;
  if (jobs <= 0) jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (cluster->distributed()) jobs = cluster->size() - 1;
  summary.jobs = jobs;
  summary.ranks = cluster->size();
  const auto ids = runnable_ids(store, def.run.max_attempts, options.retry_failed);
  std::ostream& log = options.log ? *options.log : std::cerr;
  if (options.progress != 0 && !ids.empty())
    log << "study " << def.name << ": evaluating " << ids.size() << (ids.size() == 1 ? " point" : " points")
        << " with " << jobs << (cluster->distributed() ? " MPI worker rank" : " worker") << (jobs > 1 ? "s" : "")
        << (summary.interrupted ? " (" + std::to_string(summary.interrupted) + " interrupted, redone)" : "") << "\n";
  summary.evaluated = evaluate_points(store, study, ids, jobs, options).evaluated;
  if (options.analysis) {
    const auto analysis = run_verification(store, study, jobs, options);
    summary.evaluated += analysis.evaluated;
    summary.warnings = analysis.warnings;
  }
  for (const auto& p : store.points()) {
    ++summary.total;
    if (p.status == PointStatus::done) ++summary.done;
    else if (p.status == PointStatus::failed) ++summary.failed;
    else ++summary.pending;
  }
  summary.seconds = seconds_since(t0);
  return summary;
}

std::string RunSummary::report() const {
  std::ostringstream s;
  s << "study " << (name.empty() ? fingerprint : name + " (" + fingerprint + ")") << ": " << done << " done, "
    << failed << " failed, " << pending << " pending of " << total << " points; " << evaluated
    << " evaluations this run with " << jobs
    << (ranks > 1 ? (jobs == 1 ? " MPI worker rank" : " MPI worker ranks") : (jobs == 1 ? " job" : " jobs"));
  if (interrupted) s << " (" << interrupted << " interrupted points redone)";
  char buf[48];
  std::snprintf(buf, sizeof buf, " in %.2f s\n", seconds);
  s << buf;
  for (const auto& w : warnings) s << "warning: " << w << "\n";
  return s.str();
}

nlohmann::json RunSummary::to_json() const {
  return {{"name", name}, {"fingerprint", fingerprint}, {"total", total}, {"done", done}, {"failed", failed},
          {"pending", pending}, {"interrupted", interrupted}, {"evaluated", evaluated},
          {"jobs", jobs}, {"ranks", ranks}, {"seconds", seconds}, {"warnings", warnings}};
}

StatusSummary study_status(const fs::path& output_dir) {
  const Store store = Store::open_existing(output_dir);
  StatusSummary s;
  s.fingerprint = store.fingerprint();
  if (auto d = store.meta("definition")) s.name = d->value("name", "");
  std::vector<double> times;
  for (const auto& p : store.points()) {
    ++s.total;
    ++s.by_stage[p.stage];
    switch (p.status) {
      case PointStatus::pending: ++s.pending; break;
      case PointStatus::running: ++s.running; break;
      case PointStatus::done: ++s.done; break;
      case PointStatus::failed:
        ++s.failed;
        s.failures.emplace_back(p.id, p.message);
        break;
    }
    if ((p.status == PointStatus::done || p.status == PointStatus::failed) && p.stage != "import")
      times.push_back(p.wall_seconds);
  }
  if (!times.empty()) {
    for (double t : times) s.total_seconds += t;
    s.mean_seconds = s.total_seconds / static_cast<double>(times.size());
    std::sort(times.begin(), times.end());
    const std::size_t n = times.size();
    s.median_seconds = n % 2 ? times[n / 2] : 0.5 * (times[n / 2 - 1] + times[n / 2]);
  }
  return s;
}

std::string StatusSummary::report() const {
  std::ostringstream s;
  s << "study " << (name.empty() ? "" : name + " ") << "(" << fingerprint << "): " << total << " points: " << done
    << " done, " << failed << " failed, " << pending << " pending";
  if (running) s << ", " << running << " running (or interrupted)";
  s << "\n  by stage:";
  for (const auto& [stage, n] : by_stage) s << " " << stage << " " << n;
  char buf[128];
  std::snprintf(buf, sizeof buf, "\n  time per point: mean %.3g s, median %.3g s, total %.3g s\n", mean_seconds,
                median_seconds, total_seconds);
  s << buf;
  for (const auto& [id, msg] : failures) s << "  failed point " << id << ": " << msg << "\n";
  return s.str();
}

nlohmann::json StatusSummary::to_json() const {
  nlohmann::json f = nlohmann::json::array();
  for (const auto& [id, msg] : failures) f.push_back({{"id", id}, {"message", msg}});
  return {{"fingerprint", fingerprint}, {"name", name}, {"total", total}, {"pending", pending},
          {"running", running}, {"done", done}, {"failed", failed}, {"by_stage", by_stage},
          {"mean_seconds", mean_seconds}, {"median_seconds", median_seconds}, {"total_seconds", total_seconds},
          {"failures", f}};
}

}  // namespace prestretch::study
