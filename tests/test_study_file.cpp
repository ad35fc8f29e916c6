// The study file: a complete file parses into the definition; every kind of mistake is an error
// that names the file, the line and the key.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "study/study_file.hpp"

using namespace prestretch::study;
namespace fs = std::filesystem;

namespace {

StudyDefinition parse(const std::string& text) { return parse_study(text, "s.toml", fs::temp_directory_path()); }

// Expects a StudyFileError whose message starts with "s.toml:LINE:" and contains the fragment.
void expect_error(const std::string& text, int line, const std::string& fragment) {
  try {
    parse(text);
    FAIL() << "no error for:\n" << text;
  } catch (const StudyFileError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("s.toml:" + std::to_string(line) + ":", 0), 0u) << msg;
    EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  }
}

const char* kAnalytic = R"(
[study]
name = "ishigami"
output = "out"

[variables]
x3 = [-3.14, 3.14]
x1 = { lower = -3.14, upper = 3.14 }
x2 = [-3, 3]

[doe]
method = "maximin-lhs"
points = 80
seed = 7

[backend]
type = "analytic"
function = "ishigami"

[targets]
y = { value = 4.0, weight = 2 }

[constraints]
y = { upper = 10 }

[sobol]
samples = 1024
bootstrap = 50

[verification]
tolerance = 0.05
budget = 3
)";

}  // namespace

TEST(StudyFile, ParsesAllSectionsAndKeepsVariableOrderOfTheFile) {
  const auto st = parse(kAnalytic);
  EXPECT_EQ(st.name, "ishigami");
  EXPECT_EQ(st.output, fs::temp_directory_path() / "out");
  ASSERT_EQ(st.variables.size(), 3u);
  EXPECT_EQ(st.variables[0].name, "x3");  // file order, not alphabetical
  EXPECT_EQ(st.variables[1].name, "x1");
  EXPECT_EQ(st.variables[2].name, "x2");
  EXPECT_DOUBLE_EQ(st.variables[2].lower, -3.0);
  EXPECT_EQ(st.doe.points, 80);
  EXPECT_EQ(st.doe.seed, 7u);
  EXPECT_EQ(st.backend.spec, "analytic:ishigami");
  ASSERT_EQ(st.targets.size(), 1u);
  EXPECT_DOUBLE_EQ(st.targets[0].value, 4.0);
  EXPECT_DOUBLE_EQ(st.targets[0].weight, 2.0);
  ASSERT_EQ(st.constraints.size(), 1u);
  EXPECT_FALSE(st.constraints[0].lower.has_value());
  EXPECT_DOUBLE_EQ(*st.constraints[0].upper, 10.0);
  EXPECT_EQ(st.sobol.samples, 1024);
  EXPECT_DOUBLE_EQ(st.verification.tolerance, 0.05);
  EXPECT_EQ(st.verification.budget, 3);
}

TEST(StudyFile, FingerprintDependsOnEvaluationsNotOnAnalysisOptions) {
  const auto a = parse(kAnalytic);
  std::string other_sobol = kAnalytic;
  other_sobol.replace(other_sobol.find("samples = 1024"), 14, "samples = 4096");
  EXPECT_EQ(parse(other_sobol).fingerprint(), a.fingerprint());
  std::string other_seed = kAnalytic;
  other_seed.replace(other_seed.find("seed = 7"), 8, "seed = 8");
  EXPECT_NE(parse(other_seed).fingerprint(), a.fingerprint());
  std::string other_bound = kAnalytic;
  other_bound.replace(other_bound.find("x2 = [-3, 3]"), 12, "x2 = [-3, 4]");
  EXPECT_NE(parse(other_bound).fingerprint(), a.fingerprint());
  EXPECT_EQ(a.fingerprint().size(), 16u);
}

TEST(StudyFile, FingerprintHoldsTheModelRevisionASpecReliesOn) {
  const auto with_spec = [](const std::string& type, const std::string& spec) {
    std::string text = kAnalytic;
    const std::string from = "type = \"analytic\"\nfunction = \"ishigami\"";
    text.replace(text.find(from), from.size(), "type = \"" + type + "\"\nspec = \"" + spec + "\"");
    return parse(text);
  };
  // A spec that sets every default that changed has no revision: its fingerprint is the one it
  // had before the change (computed without the key).
  const auto explicit_old = with_spec("arm", "arm:coarse,fibre-frame=mesh,contact_k=200");
  EXPECT_FALSE(explicit_old.identity()["backend"].contains("model_revision"));
  const auto relies = with_spec("arm", "arm:coarse");
  EXPECT_EQ(relies.identity()["backend"]["model_revision"],
            "arm model revision 2: fibre-frame=unstretched (was mesh), contact_k=400 (was 200)");
  EXPECT_EQ(with_spec("arm", "arm:coarse,contact_k=400").identity()["backend"]["model_revision"],
            "arm model revision 2: fibre-frame=unstretched (was mesh)");
  EXPECT_EQ(with_spec("analytic", "analytic:elbow-line").identity()["backend"]["model_revision"],
            "elbow-line model revision 2: fibre-frame=unstretched (was mesh)");
  EXPECT_FALSE(with_spec("analytic", "analytic:elbow-line:fibre-frame=mesh").identity()["backend"].contains("model_revision"));
  EXPECT_FALSE(parse(kAnalytic).identity()["backend"].contains("model_revision"));
}

TEST(StudyFile, ErrorsNameFileLineAndKey) {
  expect_error("[doe]\npoints = 10\nmethd = \"lhs\"\n[backend]\ntype='analytic'\nfunction='ishigami'\n", 3,
               "unknown key 'doe.methd'");
  expect_error("[doe]\npoints = \"ten\"\n[backend]\ntype='analytic'\nfunction='ishigami'\n", 2,
               "'doe.points' must be an integer");
  expect_error("[doe]\npoints = 10\n[backend]\ntype = 'abaqus'\n", 4, "unknown backend type 'abaqus'");
  expect_error("[variables]\nx = [1, 0]\n[doe]\npoints=3\n[backend]\ntype='analytic'\nfunction='ishigami'\n", 2,
               "lower bound must be below");
  expect_error("[variables]\nx = [0, 1, 2]\n", 2, "must be [lower, upper]");
  expect_error("[doe]\npoints = 10\n[backend]\ntype='analytic'\nfunction='ishigami'\n[sobol]\nsamples = 10\n", 7,
               "'sobol.samples' must be between");
  expect_error("[doe]\npoints = 10\n[backend]\ntype='analytic'\nfunction='ishigami'\n[oprimizer]\nstarts=3\n", 6,
               "unknown key 'oprimizer'");
  expect_error("[doe]\npoints = 10\n[backend]\ntype='analytic'\nfunction='ishigami'\n[verification]\ntolerance = -1\n",
               7, "must be positive");
  expect_error("[doe]\npoints = 10\nmethod = 'olhs'\n[backend]\ntype='analytic'\nfunction='ishigami'\n", 3,
               "unknown DOE method 'olhs'");
  // TOML syntax errors carry the parser's position.
  expect_error("[doe]\npoints = 10\nseed = = 3\n", 3, "");
}

TEST(StudyFile, CommandBackendNeedsResponsesAndExistingTemplates) {
  const std::string base = "[variables]\nx = [0, 1]\n[doe]\npoints = 4\n[backend]\ntype = 'command'\n";
  expect_error(base + "command = ['true']\n", 1, "'study.responses' must name");
  expect_error(base + "command = ['true']\ntemplates = ['no-such-template.inp']\n", 8, "not found");
  expect_error(base + "command = ['true']\nformat = 'xml'\n", 8, "unknown output format 'xml'");
  expect_error("[study]\nresponses = ['r']\n[variables]\nx = [0, 1]\n[doe]\npoints = 4\n[backend]\ntype='command'\n"
               "command=['true']\n[targets]\nq = 1\n",
               11, "target 'q' is not one of study.responses");
  const auto st = parse("[study]\nresponses = ['r', 's']\n" + base + "command = ['sh', 'run.sh', '{{x}}']\ntimeout = 5\n"
                        "format = 'regex'\nregex = 'r=(?<r>\\S+) s=(?<s>\\S+)'\n[backend.constants]\nlabel = 'a b'\n");
  EXPECT_EQ(st.backend.command.command.size(), 3u);
  EXPECT_EQ(st.backend.command.responses, (std::vector<std::string>{"r", "s"}));
  EXPECT_DOUBLE_EQ(st.backend.command.timeout_seconds, 5.0);
  EXPECT_EQ(st.backend.command.constants.at("label"), "a b");
  EXPECT_EQ(st.backend.command.work_root, st.output / "work");
}

TEST(StudyFile, MissingFileIsAClearError) {
  EXPECT_THROW(load_study("/nonexistent/study.toml"), StudyFileError);
}
