#include "fe_backend/command.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace prestretch::fe_backend {
namespace fs = std::filesystem;

namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) throw std::runtime_error(path.string() + ": cannot write");
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// Parses a whole field as a finite double (strtod accepts what the solver prints, e.g. 1.5E+02).
bool parse_double(const std::string& text, double& value) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  value = std::strtod(t.c_str(), &end);
  return end == t.c_str() + t.size() && errno != ERANGE && std::isfinite(value);
}

// std::regex (ECMAScript) has no named groups: translate (?<name>...) to a plain group and
// record which group number carries which name. Escapes and character classes are skipped so
// that "\(" and "[(]" do not count as groups.
std::string translate_named_groups(const std::string& pattern, std::map<std::string, int>& groups) {
  std::string out;
  int count = 0;
  bool in_class = false;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    const char c = pattern[i];
    if (c == '\\') {
      out += c;
      if (i + 1 < pattern.size()) out += pattern[++i];
      continue;
    }
    if (in_class) {
      if (c == ']') in_class = false;
      out += c;
      continue;
    }
    if (c == '[') {
      in_class = true;
      out += c;
      continue;
    }
    if (c == '(') {
      if (i + 1 < pattern.size() && pattern[i + 1] == '?') {
        if (i + 2 < pattern.size() && pattern[i + 2] == '<' && i + 3 < pattern.size() &&
            pattern[i + 3] != '=' && pattern[i + 3] != '!') {
          const auto close = pattern.find('>', i + 3);
          if (close == std::string::npos)
            throw std::invalid_argument("regex: unterminated group name in '" + pattern + "'");
          const std::string name = pattern.substr(i + 3, close - i - 3);
          ++count;
          if (!groups.emplace(name, count).second)
            throw std::invalid_argument("regex: group name '" + name + "' used twice");
          out += '(';
          i = close;
          continue;
        }
        out += c;  // (?: (?= (?! : not capturing
        continue;
      }
      ++count;
    }
    out += c;
  }
  return out;
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// FNV-1a 64 (Fowler–Noll–Vo): a stable, platform-independent name for a point's work dir.
std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

// The executable execve will run: a path with '/' as it is, otherwise the first match on PATH.
std::string resolve_executable(const std::string& name) {
  if (name.find('/') != std::string::npos) return access(name.c_str(), X_OK) == 0 ? name : "";
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  std::size_t start = 0;
  while (start <= dirs.size()) {
    auto end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    std::string dir = dirs.substr(start, end - start);
    if (dir.empty()) dir = ".";
    const std::string candidate = dir + "/" + name;
    struct stat st {};
    if (stat(candidate.c_str(), &st) == 0 && S_ISREG(st.st_mode) && access(candidate.c_str(), X_OK) == 0)
      return candidate;
    start = end + 1;
  }
  return "";
}

struct ProcessResult {
  std::string exec_error;  // non-empty: the program never started
  bool timed_out = false;
  int exit_code = -1;
  int signal = 0;
};

// fork + execve in its own process group, stdout/stderr to files in the work dir. Only
// async-signal-safe calls happen in the child (other worker threads may hold malloc's lock).
ProcessResult run_process(const std::string& executable, const std::vector<std::string>& args,
                          const fs::path& dir, double timeout_seconds) {
  ProcessResult result;
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const std::string dir_s = dir.string();
  const std::string out_s = (dir / "stdout.txt").string(), err_s = (dir / "stderr.txt").string();
  const int out_fd = open(out_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int err_fd = open(err_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int null_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
  int status_pipe[2] = {-1, -1};
  if (out_fd < 0 || err_fd < 0 || null_fd < 0 || pipe2(status_pipe, O_CLOEXEC) != 0) {
    result.exec_error = std::string("cannot set up the process: ") + std::strerror(errno);
    for (int fd : {out_fd, err_fd, null_fd, status_pipe[0], status_pipe[1]})
      if (fd >= 0) close(fd);
    return result;
  }
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    int err = 0;
    if (chdir(dir_s.c_str()) != 0 || dup2(null_fd, 0) < 0 || dup2(out_fd, 1) < 0 || dup2(err_fd, 2) < 0) {
      err = errno;
    } else {
      execve(executable.c_str(), argv.data(), environ);
      err = errno;
    }
    [[maybe_unused]] auto n = write(status_pipe[1], &err, sizeof err);
    _exit(127);
  }
  close(out_fd);
  close(err_fd);
  close(null_fd);
  close(status_pipe[1]);
  if (pid < 0) {
    result.exec_error = std::string("fork failed: ") + std::strerror(errno);
    close(status_pipe[0]);
    return result;
  }
  setpgid(pid, pid);  // also from the parent, so the group exists before any kill below
  int child_errno = 0;
  ssize_t got;
  do got = read(status_pipe[0], &child_errno, sizeof child_errno);
  while (got < 0 && errno == EINTR);
  close(status_pipe[0]);
  if (got == static_cast<ssize_t>(sizeof child_errno)) {
    waitpid(pid, nullptr, 0);
    result.exec_error = "cannot execute '" + executable + "': " + std::strerror(child_errno);
    return result;
  }
  const auto start = std::chrono::steady_clock::now();
  auto pause = std::chrono::microseconds(200);
  int status = 0;
  for (;;) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) break;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (timeout_seconds > 0 && elapsed > timeout_seconds) {
      kill(-pid, SIGKILL);  // the whole group: a wrapper script's children die too
      waitpid(pid, &status, 0);
      result.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, std::chrono::microseconds(20000));
  }
  if (WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) result.signal = WTERMSIG(status);
  return result;
}

}  // namespace

OutputFormat parse_output_format(const std::string& name) {
  if (name == "key-value" || name == "keyvalue") return OutputFormat::key_value;
  if (name == "json") return OutputFormat::json;
  if (name == "regex") return OutputFormat::regex;
  throw std::invalid_argument("unknown output format '" + name + "' (key-value, json, regex)");
}

std::string format_full_precision(double value) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", value);
  return buf;
}

std::string shell_quote(const std::string& text) {
  std::string out = "'";
  for (char c : text) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}

std::string substitute(const std::string& text, const NamedValues& values,
                       const std::map<std::string, std::string>& constants, bool quote) {
  std::string out;
  std::size_t pos = 0;
  for (;;) {
    const auto open = text.find("{{", pos);
    if (open == std::string::npos) {
      out.append(text, pos, std::string::npos);
      return out;
    }
    const auto close = text.find("}}", open + 2);
    if (close == std::string::npos)
      throw std::invalid_argument("unterminated placeholder '" + text.substr(open, 20) + "'");
    out.append(text, pos, open - pos);
    const std::string name = trim(text.substr(open + 2, close - open - 2));
    std::string replacement;
    if (auto v = values.find(name); v != values.end()) replacement = format_full_precision(v->second);
    else if (auto c = constants.find(name); c != constants.end()) replacement = c->second;
    else throw std::invalid_argument("unknown placeholder {{" + name + "}}");
    out += quote ? shell_quote(replacement) : replacement;
    pos = close + 2;
  }
}

NamedValues parse_responses(const std::string& text, OutputFormat format, const std::string& regex,
                            const std::vector<std::string>& responses) {
  NamedValues found;
  if (format == OutputFormat::json) {
    nlohmann::json doc;
    try {
      doc = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
      throw std::runtime_error(std::string("output is not JSON: ") + e.what());
    }
    if (!doc.is_object()) throw std::runtime_error("output JSON is not an object");
    for (const auto& r : responses) {
      auto it = doc.find(r);
      if (it == doc.end()) throw std::runtime_error("response '" + r + "' missing from the output");
      if (!it->is_number() || !std::isfinite(it->get<double>()))
        throw std::runtime_error("response '" + r + "' is not a finite number");
      found[r] = it->get<double>();
    }
    return found;
  }
  if (format == OutputFormat::key_value) {
    std::istringstream in(text);
    std::string line;
    std::map<std::string, std::string> raw;
    while (std::getline(in, line)) {
      if (auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
      line = trim(line);
      if (line.empty()) continue;
      auto sep = line.find_first_of("=:");
      if (sep == std::string::npos) sep = line.find_first_of(" \t");
      if (sep == std::string::npos) continue;
      raw[trim(line.substr(0, sep))] = trim(line.substr(sep + 1));  // the last line wins
    }
    for (const auto& r : responses) {
      auto it = raw.find(r);
      if (it == raw.end()) throw std::runtime_error("response '" + r + "' missing from the output");
      double v;
      if (!parse_double(it->second, v))
        throw std::runtime_error("response '" + r + "' is not a number: '" + it->second + "'");
      found[r] = v;
    }
    return found;
  }
  std::map<std::string, int> groups;
  const std::regex re(translate_named_groups(regex, groups));
  std::map<std::string, std::string> last;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator(); ++it)
    for (const auto& [name, index] : groups)
      if ((*it)[index].matched) last[name] = (*it)[index].str();
  for (const auto& r : responses) {
    auto it = last.find(r);
    if (it == last.end()) throw std::runtime_error("response '" + r + "': the regex never matched");
    double v;
    if (!parse_double(it->second, v))
      throw std::runtime_error("response '" + r + "' is not a number: '" + it->second + "'");
    found[r] = v;
  }
  return found;
}

CommandBackend::CommandBackend(CommandOptions options) : options_(std::move(options)) {
  if (options_.command.empty()) throw std::invalid_argument("command backend: empty command");
  if (options_.responses.empty()) throw std::invalid_argument("command backend: no responses named");
  for (const auto& t : options_.templates) {
    if (!fs::is_regular_file(t)) throw std::invalid_argument("command backend: template '" + t.string() + "' not found");
    template_text_.push_back(read_text(t));
  }
  for (const auto& f : options_.files)
    if (!fs::exists(f)) throw std::invalid_argument("command backend: file '" + f.string() + "' not found");
  if (options_.format == OutputFormat::regex) {
    std::map<std::string, int> groups;
    try {
      std::regex test(translate_named_groups(options_.regex, groups));
    } catch (const std::regex_error& e) {
      throw std::invalid_argument("command backend: regex '" + options_.regex + "' does not compile: " + e.what());
    }
    for (const auto& r : options_.responses)
      if (!groups.count(r))
        throw std::invalid_argument("command backend: regex has no group (?<" + r + ">...) for response '" + r + "'");
  }
  const std::string program = options_.shell ? std::string("/bin/sh") : options_.command.front();
  if (program.find("{{") == std::string::npos) {
    std::string exe = resolve_executable(program);
    if (exe.empty()) throw std::invalid_argument("command backend: executable '" + program + "' not found or not executable");
    // A relative path with '/' is relative to where the study starts, not to the work dir.
    if (!options_.shell && program.find('/') != std::string::npos) options_.command.front() = fs::absolute(exe).string();
  }
  options_.work_root = fs::absolute(options_.work_root);
}

Evaluation CommandBackend::evaluate(const NamedValues& point) {
  const auto t0 = std::chrono::steady_clock::now();
  Evaluation ev;
  ev.status = Status::failed;
  auto finish = [&]() -> Evaluation {
    ev.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return ev;
  };
  fs::path dir;
  try {
    std::string key;
    for (const auto& [n, v] : point) key += n + "=" + format_full_precision(v) + ";";
    const std::string base = "point-" + hex64(fnv1a(key)).substr(0, 12);
    std::error_code ec;
    fs::create_directories(options_.work_root, ec);
    // mkdir is atomic: two workers evaluating the same point never share a directory.
    for (int k = 1;; ++k) {
      dir = options_.work_root / (k == 1 ? base : base + "-" + std::to_string(k));
      if (mkdir(dir.c_str(), 0755) == 0) break;
      if (errno != EEXIST) throw std::runtime_error("cannot create work dir " + dir.string() + ": " + std::strerror(errno));
    }
    ev.diagnostics["work_dir"] = dir.string();
    auto constants = options_.constants;
    constants["workdir"] = dir.string();
    for (std::size_t i = 0; i < options_.templates.size(); ++i)
      write_text(dir / options_.templates[i].filename(), substitute(template_text_[i], point, constants));
    for (const auto& f : options_.files)
      fs::copy(f, dir / f.filename(), fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    std::vector<std::string> args;
    std::string executable;
    if (options_.shell) {
      std::string line;
      for (const auto& a : options_.command) line += (line.empty() ? "" : " ") + substitute(a, point, constants, true);
      args = {"/bin/sh", "-c", line};
      executable = "/bin/sh";
    } else {
      for (const auto& a : options_.command) args.push_back(substitute(a, point, constants));
      executable = resolve_executable(args.front());
      if (executable.empty()) {
        ev.message = "executable '" + args.front() + "' not found";
        return finish();
      }
    }
    ev.diagnostics["command"] = args;
    const ProcessResult pr = run_process(executable, args, dir, options_.timeout_seconds);
    if (!pr.exec_error.empty()) {
      ev.message = pr.exec_error;
      return finish();
    }
    ev.diagnostics["timed_out"] = pr.timed_out;
    if (pr.timed_out) {
      ev.message = "timed out after " + format_full_precision(options_.timeout_seconds) + " s (process group killed)";
      return finish();
    }
    if (pr.signal != 0) {
      ev.diagnostics["signal"] = pr.signal;
      ev.message = std::string("killed by signal ") + std::to_string(pr.signal) + " (" + strsignal(pr.signal) + ")";
      return finish();
    }
    ev.diagnostics["exit_code"] = pr.exit_code;
    if (pr.exit_code != 0) {
      ev.message = "exit status " + std::to_string(pr.exit_code) + " (see " + (dir / "stderr.txt").string() + ")";
      return finish();
    }
    const fs::path out = dir / options_.output;
    if (!fs::exists(out)) {
      ev.message = "output file " + out.string() + " missing";
      return finish();
    }
    try {
      ev.responses = parse_responses(read_text(out), options_.format, options_.regex, options_.responses);
    } catch (const std::exception& e) {
      ev.message = out.string() + ": " + e.what();
      return finish();
    }
    ev.status = Status::ok;
    if (!options_.keep_work_dirs) {
      fs::remove_all(dir, ec);
      ev.diagnostics.erase("work_dir");
    }
  } catch (const std::exception& e) {
    ev.status = Status::failed;
    ev.responses.clear();
    ev.message = e.what();
  }
  return finish();
}

std::vector<Evaluation> CommandBackend::evaluate_batch(const std::vector<NamedValues>& points) {
  std::vector<Evaluation> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(evaluate(p));
  return out;
}

}  // namespace prestretch::fe_backend
