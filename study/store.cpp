#include "study/store.hpp"

#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <set>
#include <system_error>

namespace prestretch::study {
namespace fs = std::filesystem;

namespace {

// A prepared statement that finalizes itself; errors name the database file.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql, const fs::path& path) : db_(db), path_(path) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK) fail("prepare");
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  [[noreturn]] void fail(const char* what) const {
    const int code = sqlite3_errcode(db_);
    std::string msg = path_.string() + ": " + what + ": " + sqlite3_errmsg(db_);
    if (code == SQLITE_BUSY || code == SQLITE_LOCKED)
      msg = path_.string() + ": the database is locked by another process (is another `prestretch study run` "
            "using this output dir?)";
    throw StoreError(msg);
  }
  Statement& bind(int i, const std::string& s) {
    sqlite3_bind_text(stmt_, i, s.c_str(), static_cast<int>(s.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Statement& bind(int i, int v) { return bind(i, static_cast<std::int64_t>(v)); }
  Statement& bind(int i, double v) {
    sqlite3_bind_double(stmt_, i, v);
    return *this;
  }
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail("step");
  }
  void run() {
    while (step()) {
    }
  }
  // Ready for the next row with new bindings (the statement stays prepared).
  void reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  std::string text(int c) const {
    const auto* p = sqlite3_column_text(stmt_, c);
    return p ? reinterpret_cast<const char*>(p) : "";
  }
  std::int64_t integer(int c) const { return sqlite3_column_int64(stmt_, c); }
  double real(int c) const { return sqlite3_column_double(stmt_, c); }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  const fs::path& path_;
};

nlohmann::json to_json(const fe_backend::NamedValues& v) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, x] : v) j[k] = x;
  return j;
}

fe_backend::NamedValues from_json_text(const std::string& text) {
  fe_backend::NamedValues out;
  if (text.empty()) return out;
  const auto doc = nlohmann::json::parse(text);  // must outlive the loop over items()
  for (const auto& [k, x] : doc.items()) out[k] = x.get<double>();
  return out;
}

const char* kSelect =
    "SELECT id, stage, iteration, point_values, status, attempts, responses, diagnostics, message, "
    "wall_seconds, host, created, started, finished FROM points";

PointRecord read_record(const Statement& s) {
  PointRecord r;
  r.id = s.integer(0);
  r.stage = s.text(1);
  r.iteration = static_cast<int>(s.integer(2));
  r.values = from_json_text(s.text(3));
  r.status = parse_point_status(s.text(4));
  r.attempts = static_cast<int>(s.integer(5));
  r.responses = from_json_text(s.text(6));
  const std::string d = s.text(7);
  r.diagnostics = d.empty() ? nlohmann::json() : nlohmann::json::parse(d);
  r.message = s.text(8);
  r.wall_seconds = s.real(9);
  r.host = s.text(10);
  r.created = s.text(11);
  r.started = s.text(12);
  r.finished = s.text(13);
  return r;
}

sqlite3* open_db(const fs::path& path, bool create, const StoreOptions& options) {
  sqlite3* db = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0) | SQLITE_OPEN_FULLMUTEX;
  if (sqlite3_open_v2(path.c_str(), &db, flags, nullptr) != SQLITE_OK) {
    std::string msg = path.string() + ": cannot open the study database: " + (db ? sqlite3_errmsg(db) : "out of memory");
    sqlite3_close(db);
    throw StoreError(msg);
  }
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  return db;
}

}  // namespace

std::string to_string(PointStatus s) {
  switch (s) {
    case PointStatus::pending: return "pending";
    case PointStatus::running: return "running";
    case PointStatus::done: return "done";
    case PointStatus::failed: return "failed";
  }
  return "pending";
}

PointStatus parse_point_status(const std::string& s) {
  if (s == "pending") return PointStatus::pending;
  if (s == "running") return PointStatus::running;
  if (s == "done") return PointStatus::done;
  if (s == "failed") return PointStatus::failed;
  throw StoreError("unknown point status '" + s + "' in the study database");
}

std::string hostname() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

std::string utc_now() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}

Store::Store(sqlite3* db, fs::path path) : db_(db), path_(std::move(path)) {}

Store::Store(Store&& other) noexcept : db_(other.db_), path_(std::move(other.path_)) { other.db_ = nullptr; }

Store::~Store() {
  if (db_) sqlite3_close(db_);
}

void Store::exec(const std::string& sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const int code = sqlite3_errcode(db_);
    std::string msg = err ? err : "error";
    sqlite3_free(err);
    if (code == SQLITE_BUSY || code == SQLITE_LOCKED)
      throw StoreError(path_.string() + ": the database is locked by another process (is another `prestretch study "
                                        "run` using this output dir?)");
    throw StoreError(path_.string() + ": " + msg);
  }
}

void Store::transaction(const std::function<void()>& body) const {
  exec("BEGIN IMMEDIATE");
  try {
    body();
    exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

namespace {
// What decides the evaluations and differs between the database's definition and this one, as
// "; they differ in backend.spec (the database: "arm:coarse", now: "arm:medium")"; "" when nothing
// named differs (or the stored definition is unreadable).
std::string definition_differences(const nlohmann::json& stored, const nlohmann::json& now) {
  if (!stored.is_object() || !now.is_object()) return "";
  const auto shown = [](const nlohmann::json* v) { return v ? v->dump() : std::string("none"); };
  const auto find = [](const nlohmann::json& j, const std::string& key) -> const nlohmann::json* {
    const auto it = j.find(key);
    return it == j.end() ? nullptr : &*it;
  };
  std::string out;
  const auto differ = [&](const std::string& name, const nlohmann::json* a, const nlohmann::json* b) {
    if ((a == nullptr) == (b == nullptr) && (a == nullptr || *a == *b)) return;
    out += (out.empty() ? "; they differ in " : ", ") + name + " (the database: " + shown(a) + ", now: " + shown(b) + ")";
  };
  for (const char* key : {"variables", "responses", "doe"}) differ(key, find(stored, key), find(now, key));
  const nlohmann::json* a = find(stored, "backend");
  const nlohmann::json* b = find(now, "backend");
  if (a && b && a->is_object() && b->is_object()) {
    std::set<std::string> keys;
    for (const auto& [k, v] : a->items()) keys.insert(k);
    for (const auto& [k, v] : b->items()) keys.insert(k);
    for (const std::string& k : keys) differ("backend." + k, find(*a, k), find(*b, k));
  } else {
    differ("backend", a, b);
  }
  return out;
}
}  // namespace

Store Store::open(const fs::path& dir, const std::string& fingerprint, const nlohmann::json& definition,
                  const StoreOptions& options) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw StoreError(dir.string() + ": cannot create the output dir" + (ec ? ": " + ec.message() : ""));
  if (access(dir.c_str(), W_OK) != 0) throw StoreError(dir.string() + ": the output dir is not writable");
  const fs::path path = dir / "study.db";
  Store store(open_db(path, true, options), path);
  // WAL: readers (study status) never block the writer; synchronous=NORMAL in WAL mode is still
  // durable against a crash of the process (only an OS crash can lose the last transaction).
  store.exec("PRAGMA journal_mode=WAL");
  store.exec("PRAGMA synchronous=NORMAL");
  store.transaction([&] {
    store.exec(
        "CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
        "CREATE TABLE IF NOT EXISTS points (id INTEGER PRIMARY KEY, stage TEXT NOT NULL, iteration INTEGER NOT NULL,"
        " point_values TEXT NOT NULL, status TEXT NOT NULL, attempts INTEGER NOT NULL DEFAULT 0, responses TEXT,"
        " diagnostics TEXT, message TEXT, wall_seconds REAL, host TEXT, created TEXT, started TEXT, finished TEXT);"
        "CREATE INDEX IF NOT EXISTS points_stage ON points(stage, iteration);");
    Statement q(store.db_, "SELECT value FROM study WHERE key = 'fingerprint'", path);
    if (q.step()) {
      const std::string existing = q.text(0);
      if (existing != fingerprint) {
        Statement stored(store.db_, "SELECT value FROM study WHERE key = 'definition'", path);
        const std::string differences =
            stored.step() ? definition_differences(nlohmann::json::parse(stored.text(0), nullptr, false), definition) : "";
        throw StoreError(path.string() + ": this database belongs to another study (fingerprint " + existing +
                         ", this study file has " + fingerprint + ")" + differences +
                         ": use another output dir, or remove the database to start over");
      }
    } else {
      Statement ins(store.db_, "INSERT INTO study (key, value) VALUES (?, ?)", path);
      ins.bind(1, std::string("fingerprint")).bind(2, fingerprint).run();
      Statement def(store.db_, "INSERT INTO study (key, value) VALUES ('definition', ?)", path);
      def.bind(1, definition.dump()).run();
      Statement created(store.db_, "INSERT INTO study (key, value) VALUES ('created', ?)", path);
      created.bind(1, utc_now()).run();
    }
  });
  return store;
}

Store Store::open_existing(const fs::path& dir, const StoreOptions& options) {
  const fs::path path = dir / "study.db";
  if (!fs::exists(path)) throw StoreError(path.string() + ": no study database here (run `prestretch study run` first)");
  Store store(open_db(path, false, options), path);
  store.fingerprint();  // fails clearly on a file that is not a study database
  return store;
}

std::string Store::fingerprint() const {
  std::lock_guard lock(mutex_);
  try {
    Statement q(db_, "SELECT value FROM study WHERE key = 'fingerprint'", path_);
    if (!q.step()) throw StoreError(path_.string() + ": not a study database (no fingerprint)");
    return q.text(0);
  } catch (const StoreError&) {
    throw;
  }
}

nlohmann::json Store::definition() const {
  std::lock_guard lock(mutex_);
  Statement q(db_, "SELECT value FROM study WHERE key = 'definition'", path_);
  if (!q.step()) return {};
  return nlohmann::json::parse(q.text(0));
}

void Store::set_meta(const std::string& key, const nlohmann::json& value) {
  std::lock_guard lock(mutex_);
  Statement s(db_, "INSERT OR REPLACE INTO study (key, value) VALUES (?, ?)", path_);
  s.bind(1, "meta:" + key).bind(2, value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)).run();
}

std::optional<nlohmann::json> Store::meta(const std::string& key) const {
  std::lock_guard lock(mutex_);
  Statement q(db_, "SELECT value FROM study WHERE key = ?", path_);
  q.bind(1, "meta:" + key);
  if (!q.step()) return std::nullopt;
  return nlohmann::json::parse(q.text(0));
}

std::vector<std::int64_t> Store::add_points(const std::string& stage, const std::vector<fe_backend::NamedValues>& values,
                                            int first_iteration) {
  std::lock_guard lock(mutex_);
  std::vector<std::int64_t> ids;
  transaction([&] {
    const std::string now = utc_now();
    Statement s(db_,
                "INSERT INTO points (stage, iteration, point_values, status, attempts, created) "
                "VALUES (?, ?, ?, 'pending', 0, ?)",
                path_);
    for (std::size_t i = 0; i < values.size(); ++i) {
      s.bind(1, stage).bind(2, first_iteration + static_cast<int>(i)).bind(3, to_json(values[i]).dump()).bind(4, now).run();
      s.reset();
      ids.push_back(sqlite3_last_insert_rowid(db_));
    }
  });
  return ids;
}

std::vector<std::int64_t> Store::add_done(const std::string& stage, const std::vector<fe_backend::NamedValues>& values,
                                          const std::vector<fe_backend::NamedValues>& responses) {
  if (values.size() != responses.size()) throw std::invalid_argument("Store::add_done: sizes differ");
  std::lock_guard lock(mutex_);
  std::vector<std::int64_t> ids;
  transaction([&] {
    const std::string now = utc_now();
    Statement s(db_,
                "INSERT INTO points (stage, iteration, point_values, status, attempts, responses, diagnostics, "
                "message, wall_seconds, host, created, finished) VALUES (?, ?, ?, 'done', 0, ?, 'null', '', 0, '', ?, ?)",
                path_);
    for (std::size_t i = 0; i < values.size(); ++i) {
      s.bind(1, stage).bind(2, static_cast<int>(i)).bind(3, to_json(values[i]).dump()).bind(4, to_json(responses[i]).dump())
          .bind(5, now).bind(6, now).run();
      s.reset();
      ids.push_back(sqlite3_last_insert_rowid(db_));
    }
  });
  return ids;
}

std::vector<PointRecord> Store::points() const {
  std::lock_guard lock(mutex_);
  Statement q(db_, std::string(kSelect) + " ORDER BY id", path_);
  std::vector<PointRecord> out;
  while (q.step()) out.push_back(read_record(q));
  return out;
}

std::optional<PointRecord> Store::point(std::int64_t id) const {
  std::lock_guard lock(mutex_);
  Statement q(db_, std::string(kSelect) + " WHERE id = ?", path_);
  q.bind(1, id);
  if (!q.step()) return std::nullopt;
  return read_record(q);
}

std::optional<PointRecord> Store::find(const std::string& stage, int iteration) const {
  std::lock_guard lock(mutex_);
  Statement q(db_, std::string(kSelect) + " WHERE stage = ? AND iteration = ? ORDER BY id LIMIT 1", path_);
  q.bind(1, stage).bind(2, iteration);
  if (!q.step()) return std::nullopt;
  return read_record(q);
}

void Store::mark_running(std::int64_t id, const std::string& host) {
  std::lock_guard lock(mutex_);
  Statement s(db_, "UPDATE points SET status = 'running', attempts = attempts + 1, host = ?, started = ? WHERE id = ?",
              path_);
  s.bind(1, host).bind(2, utc_now()).bind(3, id).run();
}

void Store::finish(std::int64_t id, const fe_backend::Evaluation& ev, const std::string& host) {
  std::lock_guard lock(mutex_);
  // One statement = one implicit transaction: committed (and durable in the WAL) on return.
  Statement s(db_,
              "UPDATE points SET status = ?, responses = ?, diagnostics = ?, message = ?, wall_seconds = ?, "
              "host = ?, finished = ? WHERE id = ?",
              path_);
  const bool ok = ev.status == fe_backend::Status::ok;
  s.bind(1, std::string(ok ? "done" : "failed"))
      .bind(2, to_json(ok ? ev.responses : fe_backend::NamedValues{}).dump())
      .bind(3, ev.diagnostics.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace))
      .bind(4, ev.message)
      .bind(5, ev.wall_seconds)
      .bind(6, host)
      .bind(7, utc_now())
      .bind(8, id)
      .run();
}

int Store::reset_running() {
  std::lock_guard lock(mutex_);
  exec("UPDATE points SET status = 'pending' WHERE status = 'running'");
  return sqlite3_changes(db_);
}

}  // namespace prestretch::study
