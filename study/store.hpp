#pragma once
// The study database: one SQLite file (study.db, WAL journal) in the output dir. Every finished
// point is committed in its own transaction the moment it completes, so `kill -9` loses nothing
// that finished. The study table holds the fingerprint of the study definition: opening the
// database with another study's definition is an error, never a silent mix of results.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fe_backend/backend.hpp"

struct sqlite3;

namespace prestretch::study {

struct StoreError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class PointStatus { pending, running, done, failed };
std::string to_string(PointStatus s);
PointStatus parse_point_status(const std::string& s);

// stage: "doe" (the design), "import" (an augmented design's finished points), "verify"
// (the backend rerun at a metamodel optimum, one per infill iteration), "rerun" (the sampled
// points closest to the optimum, evaluated again).
struct PointRecord {
  std::int64_t id = 0;
  std::string stage = "doe";
  int iteration = 0;  // verify: infill iteration; rerun: rank; doe: row of the design
  fe_backend::NamedValues values;
  PointStatus status = PointStatus::pending;
  int attempts = 0;
  fe_backend::NamedValues responses;
  nlohmann::json diagnostics;
  std::string message;
  double wall_seconds = 0.0;
  std::string host;
  std::string created, started, finished;  // ISO 8601 UTC
};

struct StoreOptions {
  int busy_timeout_ms = 3000;  // how long to wait for another process's write lock
};

class Store {
 public:
  // Opens (creating when absent) DIR/study.db for the study with this fingerprint. Throws
  // StoreError when the database belongs to another study, is locked by another process, or
  // the dir is not writable.
  static Store open(const std::filesystem::path& dir, const std::string& fingerprint,
                    const nlohmann::json& definition, const StoreOptions& options = {});
  // Opens an existing DIR/study.db whatever its study (status, report). Throws when absent.
  static Store open_existing(const std::filesystem::path& dir, const StoreOptions& options = {});

  Store(Store&&) noexcept;
  Store& operator=(Store&&) = delete;
  Store(const Store&) = delete;
  ~Store();

  std::string fingerprint() const;
  nlohmann::json definition() const;  // the study definition recorded at creation
  std::filesystem::path path() const { return path_; }

  // Small named JSON records next to the points (the definition of the last run, the metamodel
  // prediction at each verification point). set_meta replaces.
  void set_meta(const std::string& key, const nlohmann::json& value);
  std::optional<nlohmann::json> meta(const std::string& key) const;

  // Inserts pending points in one transaction; returns their ids in order.
  std::vector<std::int64_t> add_points(const std::string& stage, const std::vector<fe_backend::NamedValues>& values,
                                       int first_iteration = 0);
  // Inserts already-evaluated points (an imported design), all in one transaction; iteration = row.
  std::vector<std::int64_t> add_done(const std::string& stage, const std::vector<fe_backend::NamedValues>& values,
                                     const std::vector<fe_backend::NamedValues>& responses);
  std::vector<PointRecord> points() const;  // ordered by id
  std::optional<PointRecord> point(std::int64_t id) const;
  std::optional<PointRecord> find(const std::string& stage, int iteration) const;

  void mark_running(std::int64_t id, const std::string& host);  // attempts += 1
  void finish(std::int64_t id, const fe_backend::Evaluation& evaluation, const std::string& host);
  // Interrupted points (status running, from a killed run) back to pending; returns how many.
  int reset_running();

 private:
  Store(sqlite3* db, std::filesystem::path path);
  void exec(const std::string& sql) const;
  // Runs body between BEGIN IMMEDIATE and COMMIT; rolls back and rethrows when it throws.
  void transaction(const std::function<void()>& body) const;
  sqlite3* db_ = nullptr;
  std::filesystem::path path_;
  mutable std::mutex mutex_;
};

std::string hostname();
std::string utc_now();

}  // namespace prestretch::study
