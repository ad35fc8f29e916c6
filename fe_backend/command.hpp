#pragma once
// The per-point external-solver backend: for every design point it makes a fresh work directory,
// writes the template input files with the {{name}} parameters substituted, runs the solver there
// and parses the responses from an output file.
//
// Safety: the command is run with fork/execve, without a shell, unless `shell` is set. Without a
// shell a substituted value is one argv element however it is spelled; with a shell every
// substituted value is single-quoted, so a value can never inject shell syntax either way.
// Numbers are written with 17 significant digits, so the solver sees exactly the double the
// design holds (printf "%.17g" round-trips IEEE binary64).
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "fe_backend/backend.hpp"

namespace prestretch::fe_backend {

enum class OutputFormat {
  key_value,  // lines "name = value" (also "name: value", "name value"); '#' starts a comment
  json,       // an object {"name": value, ...} (nested objects are not searched)
  regex       // an ECMAScript regex with one named group (?<name>...) per response; last match wins
};

struct CommandOptions {
  // argv; each element may contain {{name}} placeholders (design values, constants, {{workdir}}).
  // With shell = true the elements are joined with spaces and run by /bin/sh -c.
  std::vector<std::string> command;
  bool shell = false;
  // Files copied into the work dir with {{name}} placeholders replaced (name kept).
  std::vector<std::filesystem::path> templates;
  // Files copied unchanged (meshes, include files).
  std::vector<std::filesystem::path> files;
  // Extra named text values usable in templates and the command (a material name, a flag).
  std::map<std::string, std::string> constants;
  // The responses to read and where from (path relative to the work dir).
  std::vector<std::string> responses;
  std::filesystem::path output = "responses.txt";
  OutputFormat format = OutputFormat::key_value;
  std::string regex;  // for OutputFormat::regex
  double timeout_seconds = 0.0;  // <= 0: no limit. On expiry the process group gets SIGKILL.
  // Work dirs are created below this directory as point-<hash>[-k]; kept after the run
  // (stdout.txt and stderr.txt of the solver are there).
  std::filesystem::path work_root = "work";
  bool keep_work_dirs = true;  // false: remove the work dir of successful points
};

// Parses a format name: "key-value" | "json" | "regex". Throws std::invalid_argument.
OutputFormat parse_output_format(const std::string& name);

// Substitutes every {{name}} in text from values (formatted %.17g) and constants; "{{" not
// followed by a known name and "}}" is an error (std::invalid_argument naming the placeholder),
// so a typo in a template cannot silently produce an input file with a literal "{{bi}}".
std::string substitute(const std::string& text, const NamedValues& values,
                       const std::map<std::string, std::string>& constants,
                       bool shell_quote = false);

// Quotes a word for /bin/sh: 'text' with every ' written as '\''.
std::string shell_quote(const std::string& text);

// Full-precision text of a double ("%.17g").
std::string format_full_precision(double value);

// Reads the responses from the text of an output file. Throws std::runtime_error naming the
// first missing or unparsable response.
NamedValues parse_responses(const std::string& text, OutputFormat format, const std::string& regex,
                            const std::vector<std::string>& responses);

class CommandBackend final : public Backend {
 public:
  // Throws std::invalid_argument for an empty command or responses list, a template or file that
  // does not exist, a regex that does not compile or lacks a group for a response, and (without a
  // shell) an executable that cannot be found on PATH: these are errors before any evaluation.
  explicit CommandBackend(CommandOptions options);
  std::string name() const override { return "command"; }
  std::vector<std::string> responses() const override { return options_.responses; }
  // Failed (never thrown) on: a missing placeholder, a work dir that cannot be made, an exec
  // failure, a non-zero exit or a signal, a timeout, a missing or unparsable output file.
  // diagnostics: {work_dir, exit_code | signal, timed_out, command}.
  Evaluation evaluate(const NamedValues& point) override;
  std::vector<Evaluation> evaluate_batch(const std::vector<NamedValues>& points) override;

  const CommandOptions& options() const { return options_; }

 private:
  CommandOptions options_;
  std::vector<std::string> template_text_;  // read once at construction
};

}  // namespace prestretch::fe_backend
