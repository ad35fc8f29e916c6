#include "fe_backend/batch_command.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "doe/table.hpp"

namespace prestretch::fe_backend {
namespace fs = std::filesystem;
namespace {

std::string replace_all(std::string s, std::string_view what, std::string_view with) {
  std::size_t pos = 0;
  while ((pos = s.find(what, pos)) != std::string::npos) {
    s.replace(pos, what.size(), with);
    pos += with.size();
  }
  return s;
}

std::string shell_quote(const std::string& s) { return "'" + replace_all(s, "'", "'\\''") + "'"; }

std::string strip_outer_quotes(std::string_view t) {
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.front()))) t.remove_prefix(1);
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.remove_suffix(1);
  if (t.size() >= 2 && ((t.front() == '\'' && t.back() == '\'') || (t.front() == '"' && t.back() == '"'))) {
    // Only when the quotes enclose the whole text (not "'a' 'b'").
    const char q = t.front();
    if (t.substr(1, t.size() - 2).find(q) == std::string_view::npos) return std::string(t.substr(1, t.size() - 2));
  }
  return std::string(t);
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

std::string tail(const std::string& s, std::size_t n) {
  return s.size() <= n ? s : "..." + s.substr(s.size() - n);
}

struct RunResult {
  bool started = true;
  int exit_status = -1;  // valid when !signalled && !timed_out
  int signal = 0;
  bool timed_out = false;
  std::string error;  // fork / pipe failure
};

RunResult run_program(const std::vector<std::string>& argv, const fs::path& out_file, const fs::path& err_file,
                      double timeout_seconds) {
  RunResult r;
  // Everything the child needs is prepared before fork(): between fork and exec only
  // async-signal-safe calls are allowed.
  std::vector<char*> cargv;
  for (const auto& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
  cargv.push_back(nullptr);
  const int out_fd = ::open(out_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int err_fd = ::open(err_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (out_fd < 0 || err_fd < 0 || null_fd < 0) {
    r.started = false;
    r.error = std::string("cannot create the output capture files: ") + std::strerror(errno);
    for (int fd : {out_fd, err_fd, null_fd})
      if (fd >= 0) ::close(fd);
    return r;
  }
  const pid_t pid = ::fork();
  if (pid < 0) {
    r.started = false;
    r.error = std::string("fork failed: ") + std::strerror(errno);
    ::close(out_fd);
    ::close(err_fd);
    ::close(null_fd);
    return r;
  }
  if (pid == 0) {
    // Own process group, so a time-out kills the program and everything it started.
    ::setpgid(0, 0);
    ::dup2(null_fd, STDIN_FILENO);
    ::dup2(out_fd, STDOUT_FILENO);
    ::dup2(err_fd, STDERR_FILENO);
    ::execvp(cargv[0], cargv.data());
    const char* msg = "prestretch batch: cannot execute the program: ";
    (void)!::write(STDERR_FILENO, msg, std::strlen(msg));
    const char* why = std::strerror(errno);
    (void)!::write(STDERR_FILENO, why, std::strlen(why));
    (void)!::write(STDERR_FILENO, "\n", 1);
    ::_exit(127);
  }
  ::close(out_fd);
  ::close(err_fd);
  ::close(null_fd);
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  while (true) {
    const pid_t w = ::waitpid(pid, &status, timeout_seconds > 0.0 ? WNOHANG : 0);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) {
      r.error = std::string("waitpid failed: ") + std::strerror(errno);
      return r;
    }
    if (timeout_seconds > 0.0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_seconds) {
      ::kill(-pid, SIGKILL);
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      r.timed_out = true;
      return r;
    }
    if (timeout_seconds > 0.0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  else r.exit_status = WEXITSTATUS(status);
  return r;
}

fs::path make_work_dir(const fs::path& root) {
  const fs::path base = root.empty() ? fs::temp_directory_path() : root;
  std::string templ = (base / "prestretch-batch-XXXXXX").string();
  if (::mkdtemp(templ.data()) == nullptr)
    throw std::runtime_error("cannot create a temporary folder in " + base.string() + ": " + std::strerror(errno));
  return templ;
}

}  // namespace

std::vector<std::string> split_command_words(std::string_view text) {
  std::vector<std::string> words;
  std::string cur;
  bool in_word = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\'') {
      const std::size_t end = text.find('\'', i + 1);
      if (end == std::string_view::npos) throw std::invalid_argument("unbalanced ' in command: " + std::string(text));
      cur.append(text.substr(i + 1, end - i - 1));
      in_word = true;
      i = end;
    } else if (c == '"') {
      std::size_t j = i + 1;
      for (; j < text.size() && text[j] != '"'; ++j) {
        if (text[j] == '\\' && j + 1 < text.size() && (text[j + 1] == '"' || text[j + 1] == '\\')) ++j;
        cur.push_back(text[j]);
      }
      if (j >= text.size()) throw std::invalid_argument("unbalanced \" in command: " + std::string(text));
      in_word = true;
      i = j;
    } else if (c == '\\' && i + 1 < text.size()) {
      cur.push_back(text[++i]);
      in_word = true;
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      if (in_word) words.push_back(cur);
      cur.clear();
      in_word = false;
    } else {
      cur.push_back(c);
      in_word = true;
    }
  }
  if (in_word) words.push_back(cur);
  return words;
}

BatchCommandOptions parse_batch_spec(std::string_view text) {
  BatchCommandOptions o;
  const std::string full = "batch:" + std::string(text);
  if (text.starts_with("sh:")) {
    const std::string script = strip_outer_quotes(text.substr(3));
    if (script.empty()) throw std::invalid_argument(full + ": empty shell script");
    o.use_shell = true;
    o.argv = {"/bin/sh", "-c", script};
  } else {
    o.argv = split_command_words(strip_outer_quotes(text));
    if (o.argv.empty()) throw std::invalid_argument(full + ": empty command (expected batch:'PROGRAM ARGS {in} {out}')");
  }
  std::string joined;
  for (const auto& w : o.argv) joined += w + " ";
  if (joined.find("{in}") == std::string::npos || joined.find("{out}") == std::string::npos)
    throw std::invalid_argument(full + ": the command must contain both {in} (points CSV) and {out} (responses CSV)");
  return o;
}

BatchCommandBackend::BatchCommandBackend(BatchCommandOptions options) : options_(std::move(options)) {
  if (options_.argv.empty()) throw std::invalid_argument("batch backend: empty command");
}

std::string BatchCommandBackend::name() const {
  std::string s = "batch:";
  if (options_.use_shell) return s + "sh:'" + options_.argv.back() + "'";
  for (std::size_t i = 0; i < options_.argv.size(); ++i) s += (i ? " " : "") + options_.argv[i];
  return s;
}

Evaluation BatchCommandBackend::evaluate(const NamedValues& point) { return evaluate_batch({point}).front(); }

std::vector<Evaluation> BatchCommandBackend::evaluate_batch(const std::vector<NamedValues>& points) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t n = points.size();
  std::vector<Evaluation> result(n);
  if (n == 0) return result;
  auto fail_all = [&](const std::string& why, const nlohmann::json& diag) {
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (auto& e : result) {
      e = Evaluation{};
      e.status = Status::failed;
      e.message = why;
      e.diagnostics = diag;
      e.wall_seconds = secs / static_cast<double>(n);
    }
    return result;
  };

  // All points must name the same variables: they become the CSV columns.
  std::vector<std::string> columns;
  for (const auto& [k, v] : points.front()) columns.push_back(k);
  Eigen::MatrixXd values(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(columns.size()));
  for (std::size_t r = 0; r < n; ++r) {
    if (points[r].size() != columns.size())
      return fail_all(name() + ": point " + std::to_string(r) + " has different variables than point 0", {});
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const auto it = points[r].find(columns[c]);
      if (it == points[r].end())
        return fail_all(name() + ": point " + std::to_string(r) + " has no variable '" + columns[c] + "'", {});
      if (!std::isfinite(it->second))
        return fail_all(name() + ": point " + std::to_string(r) + " variable '" + columns[c] + "' is not finite", {});
      values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = it->second;
    }
  }

  fs::path work;
  try {
    work = make_work_dir(options_.work_root);
  } catch (const std::exception& e) {
    return fail_all(name() + ": " + e.what(), {});
  }
  const fs::path in_csv = fs::absolute(work / "points.csv"), out_csv = fs::absolute(work / "responses.csv");
  struct Cleanup {
    fs::path dir;
    bool keep;
    ~Cleanup() {
      std::error_code ec;
      if (!keep) fs::remove_all(dir, ec);
    }
  } cleanup{work, options_.keep_work_dir};

  nlohmann::json diag;
  diag["work_dir"] = work.string();
  try {
    doe::write_csv(in_csv, doe::Table{columns, values});
  } catch (const std::exception& e) {
    return fail_all(name() + ": cannot write the points: " + e.what(), diag);
  }

  std::vector<std::string> argv = options_.argv;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const bool script = options_.use_shell && i + 1 == argv.size();
    const std::string in_s = script ? shell_quote(in_csv.string()) : in_csv.string();
    const std::string out_s = script ? shell_quote(out_csv.string()) : out_csv.string();
    argv[i] = replace_all(replace_all(argv[i], "{in}", in_s), "{out}", out_s);
  }
  diag["argv"] = argv;
  const RunResult run = run_program(argv, work / "stdout.txt", work / "stderr.txt", options_.timeout_seconds);
  const std::string err_text = read_text(work / "stderr.txt");
  diag["stderr"] = err_text;
  diag["stdout"] = tail(read_text(work / "stdout.txt"), 4000);
  const std::string err_tail = err_text.empty() ? "" : "; stderr: " + tail(err_text, 600);
  if (!run.started || !run.error.empty()) return fail_all(name() + ": " + run.error, diag);
  if (run.timed_out)
    return fail_all(name() + ": killed after the time-out of " + std::to_string(options_.timeout_seconds) + " s" +
                        err_tail,
                    diag);
  if (run.signal != 0)
    return fail_all(name() + ": the program was killed by signal " + std::to_string(run.signal) + " (" +
                        strsignal(run.signal) + ")" + err_tail,
                    diag);
  diag["exit_status"] = run.exit_status;
  if (run.exit_status != 0)
    return fail_all(name() + ": the program exited with status " + std::to_string(run.exit_status) + err_tail, diag);
  if (!fs::exists(out_csv))
    return fail_all(name() + ": the program exited normally but wrote no output file {out}" + err_tail, diag);

  doe::Table table;
  try {
    table = doe::read_csv(out_csv);
  } catch (const std::exception& e) {
    return fail_all(name() + ": bad output: " + e.what() + err_tail, diag);
  }
  if (static_cast<std::size_t>(table.values.rows()) != n)
    return fail_all(name() + ": output " + out_csv.filename().string() + " has " + std::to_string(table.values.rows()) +
                        " rows, expected one per point (" + std::to_string(n) + ")" + err_tail,
                    diag);
  std::vector<Eigen::Index> response_cols;
  std::vector<std::string> response_names;
  for (Eigen::Index c = 0; c < static_cast<Eigen::Index>(table.columns.size()); ++c) {
    const auto& col = table.columns[static_cast<std::size_t>(c)];
    if (std::find(columns.begin(), columns.end(), col) != columns.end()) continue;  // echoed input
    response_cols.push_back(c);
    response_names.push_back(col);
  }
  if (response_cols.empty())
    return fail_all(name() + ": output has no response column (only the input columns)" + err_tail, diag);
  last_responses_ = response_names;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (std::size_t r = 0; r < n; ++r) {
    auto& e = result[r];
    for (std::size_t k = 0; k < response_cols.size(); ++k)
      e.responses[response_names[k]] = table.values(static_cast<Eigen::Index>(r), response_cols[k]);
    e.wall_seconds = secs / static_cast<double>(n);
    e.diagnostics = {{"batch_size", n}, {"row", r}};
    if (options_.keep_work_dir) e.diagnostics["work_dir"] = work.string();
    if (!err_text.empty()) e.diagnostics["stderr"] = tail(err_text, 4000);
  }
  return result;
}

}  // namespace prestretch::fe_backend
