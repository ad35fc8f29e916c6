#pragma once
// Batch external-command backend (spec "batch:'CMD ARGS {in} {out}'"): writes all points to one CSV
// (header = variable names, one row per point, full precision), runs the program ONCE and reads a CSV
// of responses with one row per point, in the same order (input columns echoed back are ignored).
//
// No shell is involved: the command is split into words like a POSIX shell would split it
// (whitespace, '...' and "..." quoting, backslash escapes) but nothing is expanded or interpreted, and
// the words are passed to execvp() with {in} and {out} replaced by the absolute CSV paths. So an
// argument such as "; rm -rf ~" reaches the program as that literal string.
// To get a shell on purpose, write "batch:sh:'SCRIPT'": SCRIPT runs as /bin/sh -c SCRIPT with
// {in} and {out} replaced by single-quoted paths.
//
// A non-zero exit, a signal, a time-out, a missing, malformed or short output file marks every point
// of the batch failed, with the reason and the tail of the program's stderr in the message (the full
// stderr is kept in diagnostics["stderr"]). The output must contain finite numbers only: a program
// that cannot compute one point fails the whole batch (run points separately to isolate it).
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "fe_backend/backend.hpp"

namespace prestretch::fe_backend {

struct BatchCommandOptions {
  std::vector<std::string> argv;  // program and arguments; "{in}" / "{out}" substituted (also inside words)
  bool use_shell = false;         // argv = {"/bin/sh", "-c", script} built from a batch:sh: spec
  double timeout_seconds = 0.0;   // 0: no limit; otherwise the program is killed (SIGKILL) after this
  std::filesystem::path work_root;  // where the per-batch temporary folder goes; empty = system temp
  bool keep_work_dir = false;       // keep the temporary folder (its path is in diagnostics["work_dir"])
};

// Parses what follows "batch:". Throws std::invalid_argument for an empty command, unbalanced quotes,
// or a command without both {in} and {out}.
BatchCommandOptions parse_batch_spec(std::string_view text);

// Splits a command line into words (POSIX-like quoting, no expansion). Throws on unbalanced quotes.
std::vector<std::string> split_command_words(std::string_view text);

class BatchCommandBackend final : public Backend {
 public:
  explicit BatchCommandBackend(BatchCommandOptions options);
  std::string name() const override;
  std::vector<std::string> responses() const override { return last_responses_; }  // known after a run
  Evaluation evaluate(const NamedValues& point) override;
  std::vector<Evaluation> evaluate_batch(const std::vector<NamedValues>& points) override;

 private:
  BatchCommandOptions options_;
  std::vector<std::string> last_responses_;
};

}  // namespace prestretch::fe_backend
