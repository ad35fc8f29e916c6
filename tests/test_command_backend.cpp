// The per-point external-solver backend against real processes (/bin/sh scripts): substitution at
// full precision, the three output formats, every failure mode, and no shell injection.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "fe_backend/command.hpp"

using namespace prestretch::fe_backend;
namespace fs = std::filesystem;

namespace {

struct Sandbox {
  fs::path dir;
  explicit Sandbox(const std::string& name)
      : dir(fs::temp_directory_path() / ("prestretch-cmd-" + name + "-" + std::to_string(getpid()))) {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Sandbox() { fs::remove_all(dir); }
  fs::path write(const std::string& name, const std::string& text) const {
    std::ofstream(dir / name) << text;
    return dir / name;
  }
  CommandOptions options() const {
    CommandOptions o;
    o.work_root = dir / "work";
    o.responses = {"y"};
    return o;
  }
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST(CommandBackend, SubstitutesAtFullPrecisionAndReadsKeyValue) {
  Sandbox box("kv");
  auto o = box.options();
  o.templates = {box.write("model.inp", "*PARAM x={{x}}, n={{ n }}, mat={{material}}\n")};
  // The script copies the parameter line to the output: y is what the solver saw.
  o.command = {"sh", "-c", "sed -n 's/.*x=\\([^,]*\\),.*/y = \\1/p' model.inp > responses.txt"};
  o.constants = {{"material", "steel"}};
  CommandBackend backend(o);
  const double x = 0.1 + 0.2;  // 0.30000000000000004: %.6g would lose it
  const auto ev = backend.evaluate({{"x", x}, {"n", 3.0}});
  ASSERT_EQ(ev.status, Status::ok) << ev.message;
  EXPECT_EQ(ev.responses.at("y"), x);  // exactly the same double
  const fs::path work = ev.diagnostics.at("work_dir").get<std::string>();
  EXPECT_EQ(slurp(work / "model.inp"), "*PARAM x=0.30000000000000004, n=3, mat=steel\n");
  EXPECT_TRUE(fs::exists(work / "stdout.txt"));
  EXPECT_TRUE(fs::exists(work / "stderr.txt"));
  // The same point again gets its own work dir.
  const auto again = backend.evaluate({{"x", x}, {"n", 3.0}});
  EXPECT_NE(again.diagnostics.at("work_dir"), ev.diagnostics.at("work_dir"));
}

TEST(CommandBackend, JsonAndNamedGroupRegexOutputs) {
  Sandbox box("formats");
  auto o = box.options();
  o.responses = {"r", "m"};
  o.command = {"sh", "-c", "echo '{\"r\": {{a}}, \"m\": -2.5e3, \"other\": \"x\"}' > out.json"};
  o.output = "out.json";
  o.format = OutputFormat::json;
  const auto ev = CommandBackend(o).evaluate({{"a", 0.125}});
  ASSERT_EQ(ev.status, Status::ok) << ev.message;
  EXPECT_EQ(ev.responses.at("r"), 0.125);
  EXPECT_EQ(ev.responses.at("m"), -2500.0);

  // A solver log: the last increment's values are the result. "(x)" and "[(]" are not groups.
  o.output = "log.txt";
  o.format = OutputFormat::regex;
  o.regex = R"(step \d+ \(ok\)[(]? r=(?<r>\S+) (?:moment )?m=(?<m>\S+))";
  o.command = {"sh", "-c", "printf 'step 1 (ok) r=0.5 m=1\\nstep 2 (ok)( r=0.519 moment m=970.25\\n' > log.txt"};
  const auto ev2 = CommandBackend(o).evaluate({});
  ASSERT_EQ(ev2.status, Status::ok) << ev2.message;
  EXPECT_EQ(ev2.responses.at("r"), 0.519);
  EXPECT_EQ(ev2.responses.at("m"), 970.25);

  o.regex = "r=(?<r>\\S+)";  // no group for m: an error before any run
  EXPECT_THROW(CommandBackend{o}, std::invalid_argument);
}

TEST(CommandBackend, FailuresAreRecordedWithTheReason) {
  Sandbox box("fail");
  auto o = box.options();
  o.command = {"sh", "-c", "echo boom >&2; exit 3"};
  auto ev = CommandBackend(o).evaluate({});
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("exit status 3"), std::string::npos) << ev.message;
  EXPECT_EQ(slurp(fs::path(ev.diagnostics.at("work_dir").get<std::string>()) / "stderr.txt"), "boom\n");

  o.command = {"sh", "-c", "true"};
  ev = CommandBackend(o).evaluate({});
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("missing"), std::string::npos) << ev.message;

  o.command = {"sh", "-c", "echo 'y = not-a-number' > responses.txt"};
  ev = CommandBackend(o).evaluate({});
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("not a number"), std::string::npos) << ev.message;

  o.command = {"sh", "-c", "kill -SEGV $$"};
  ev = CommandBackend(o).evaluate({});
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("signal 11"), std::string::npos) << ev.message;

  o.templates = {box.write("t.inp", "x={{typo}}\n")};
  o.command = {"true"};
  ev = CommandBackend(o).evaluate({{"x", 1.0}});
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("unknown placeholder {{typo}}"), std::string::npos) << ev.message;
}

TEST(CommandBackend, TimeoutKillsTheWholeProcessGroup) {
  Sandbox box("timeout");
  auto o = box.options();
  // The child sleep would outlive a kill of only the shell; it writes a marker if it survives.
  o.command = {"sh", "-c", "(sleep 1.5; echo alive > survived.txt) & sleep 30"};
  o.timeout_seconds = 0.3;
  const auto t0 = std::chrono::steady_clock::now();
  const auto ev = CommandBackend(o).evaluate({});
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(ev.status, Status::failed);
  EXPECT_NE(ev.message.find("timed out"), std::string::npos) << ev.message;
  EXPECT_LT(elapsed, 5.0);
  EXPECT_TRUE(ev.diagnostics.at("timed_out").get<bool>());
  std::this_thread::sleep_for(std::chrono::milliseconds(1800));
  EXPECT_FALSE(fs::exists(fs::path(ev.diagnostics.at("work_dir").get<std::string>()) / "survived.txt"));
}

TEST(CommandBackend, MissingExecutableIsAnErrorBeforeAnyRun) {
  Sandbox box("missing");
  auto o = box.options();
  o.command = {"prestretch-no-such-solver-xyz", "in.inp"};
  EXPECT_THROW(CommandBackend{o}, std::invalid_argument);
  o.command = {"./nope.sh"};
  EXPECT_THROW(CommandBackend{o}, std::invalid_argument);
  o.command = {"sh"};
  o.templates = {box.dir / "absent.inp"};
  EXPECT_THROW(CommandBackend{o}, std::invalid_argument);
}

TEST(CommandBackend, ValuesNeverInjectShellSyntax) {
  Sandbox box("inject");
  const fs::path canary = box.dir / "canary";
  const std::string hostile = "1; touch " + canary.string() + "; echo $(touch " + canary.string() + ")'\"`";
  // Without a shell: the argument reaches the program as one literal argv element.
  auto o = box.options();
  o.constants = {{"label", hostile}};
  o.command = {"sh", "-c", "printf '%s' \"$1\" > arg.txt; echo 'y = 1' > responses.txt", "sh", "{{label}}"};
  auto ev = CommandBackend(o).evaluate({});
  ASSERT_EQ(ev.status, Status::ok) << ev.message;
  EXPECT_EQ(slurp(fs::path(ev.diagnostics.at("work_dir").get<std::string>()) / "arg.txt"), hostile);
  EXPECT_FALSE(fs::exists(canary));
  // With a shell the study asked for: the value is single-quoted, still literal.
  o.shell = true;
  o.command = {"printf '%s'", "{{label}}", "> arg.txt; echo 'y = 1' > responses.txt"};
  ev = CommandBackend(o).evaluate({});
  ASSERT_EQ(ev.status, Status::ok) << ev.message;
  EXPECT_EQ(slurp(fs::path(ev.diagnostics.at("work_dir").get<std::string>()) / "arg.txt"), hostile);
  EXPECT_FALSE(fs::exists(canary));
  EXPECT_EQ(shell_quote("a'b"), "'a'\\''b'");
}

TEST(CommandBackend, SubstituteAndFormatHelpers) {
  EXPECT_EQ(format_full_precision(0.1), "0.10000000000000001");
  EXPECT_EQ(std::strtod(format_full_precision(M_PI).c_str(), nullptr), M_PI);
  EXPECT_EQ(substitute("a {{x}} b {{c}}", {{"x", 2.5}}, {{"c", "q"}}), "a 2.5 b q");
  EXPECT_THROW(substitute("a {{x", {{"x", 1.0}}, {}), std::invalid_argument);
  EXPECT_THROW(parse_responses("y = 1\n", OutputFormat::key_value, "", {"z"}), std::runtime_error);
  EXPECT_EQ(parse_responses("# c\ny: 1.5e2 # note\n", OutputFormat::key_value, "", {"y"}).at("y"), 150.0);
}
