// A whole study on Friedman's function #1 (5-D, known Sobol indices): DOE -> evaluations ->
// RBF fit -> Sobol -> SLSQP toward a target -> verification with the backend -> reruns -> report.
// The numbers are checked against independent references: the closed-form/quadrature indices of
// fe_backend::friedman_indices(), and the analytic function itself evaluated at the optimum.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "fe_backend/analytic.hpp"
#include "study/analysis.hpp"
#include "study/report.hpp"
#include "study/runner.hpp"

using namespace prestretch;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("prestretch-e2e-" + name + "-" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

const char* kFriedman = R"(
[study]
name = "friedman"
output = "out"

[doe]
method = "maximin-lhs"
points = 120
seed = 11

[backend]
type = "analytic"
function = "friedman"

[targets]
y = 20.0

[sobol]
samples = 8192
bootstrap = 100
seed = 5

[optimizer]
starts = 6
near_optimal = 0.5

[verification]
tolerance = 0.05
budget = 5
rerun_closest = 2
)";

}  // namespace

TEST(StudyEndToEnd, FriedmanStudyFindsTheKnownAnswers) {
  const fs::path dir = temp_dir("friedman");
  std::ofstream(dir / "friedman.toml") << kFriedman;
  const auto def = study::load_study(dir / "friedman.toml");
  study::RunOptions options;
  options.jobs = 2;
  options.progress = 0;
  const auto summary = study::run_study(def, options);
  EXPECT_EQ(summary.failed, 0);
  EXPECT_EQ(summary.pending, 0);
  EXPECT_GE(summary.done, 120 + 1 + 2);

  const auto store = study::Store::open_existing(dir / "out");
  const auto prepared = study::prepare(def);
  const auto a = study::assemble(store, prepared.definition);

  // Metamodel accuracy: leave-one-out R^2 of the HMQ RBF on 120 points of Friedman #1
  // (scipy's multiquadric RBFInterpolator reaches 0.9993 training-free on 150 LHS points).
  const auto* fit = a.fit("y");
  ASSERT_NE(fit, nullptr);
  EXPECT_GT(fit->accuracy.loo_r2, 0.99);
  EXPECT_GE(fit->accuracy.n_points, 121);

  // Sobol indices of the metamodel against the reference indices of the function.
  const auto ref = fe_backend::friedman_indices();
  ASSERT_TRUE(a.sobol.count("y"));
  const auto& s = a.sobol.at("y");
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(s.first(i), ref.first(i), 0.03) << "S_" << i + 1;
    EXPECT_NEAR(s.total(i), ref.total(i), 0.03) << "T_" << i + 1;
    EXPECT_LE(s.first_ci(i, 0), s.first(i));
    EXPECT_GE(s.first_ci(i, 1), s.first(i));
  }

  // The optimum, verified with the backend: the last verification step meets the tolerance, and
  // the function itself (evaluated here independently) agrees at that point.
  ASSERT_FALSE(a.verification.empty());
  const auto& last = a.verification.back();
  EXPECT_TRUE(last.verified);
  EXPECT_TRUE(a.verified);
  EXPECT_LE(last.f_fm, 0.05);
  fe_backend::AnalyticBackend friedman(fe_backend::parse_analytic_spec("friedman"));
  const auto check = friedman.evaluate(last.point);
  ASSERT_EQ(check.status, fe_backend::Status::ok);
  EXPECT_NEAR(check.responses.at("y"), 20.0, 0.05);
  EXPECT_DOUBLE_EQ(check.responses.at("y"), last.actual.at("y"));
  // F_SM is the metamodel's own objective at its optimum: (near) zero since 20 is reachable.
  EXPECT_LT(last.f_sm, 1e-3);

  // Near-optimal set: every point listed really is near-optimal on the function (tolerance 0.5
  // on the metamodel + metamodel error), and the manifold is spread out, not a single point.
  ASSERT_TRUE(a.optimum.has_value());
  const auto& near = a.optimum->near_optimal;
  EXPECT_GT(near.count, 5);
  for (Eigen::Index i = 0; i < near.points.rows(); ++i) {
    Eigen::VectorXd x = near.points.row(i).transpose();
    EXPECT_NEAR(friedman.value(x), 20.0, 0.5 + 3 * fit->accuracy.loo_rms);
  }

  // The range of y over the design points, against the function evaluated here at the DOE's
  // points, and where the target 20 lies in it.
  std::vector<double> ys;
  for (const auto& p : store.points()) {
    if (p.stage != "doe") continue;
    Eigen::VectorXd x(5);
    for (int i = 0; i < 5; ++i) x[i] = p.values.at(prepared.definition.variables.at(i).name);
    ys.push_back(friedman.value(x));
  }
  std::sort(ys.begin(), ys.end());
  ASSERT_EQ(ys.size(), 120u);
  ASSERT_EQ(a.ranges.size(), 1u);
  const auto& range = a.ranges[0];
  EXPECT_EQ(range.response, "y");
  EXPECT_EQ(range.points, 120);
  EXPECT_NEAR(range.min, ys.front(), 1e-12);
  EXPECT_NEAR(range.max, ys.back(), 1e-12);
  EXPECT_NEAR(range.median, 0.5 * (ys[59] + ys[60]), 1e-12);
  ASSERT_TRUE(range.target.has_value());
  EXPECT_EQ(*range.target, 20.0);
  EXPECT_EQ(range.below, std::count_if(ys.begin(), ys.end(), [](double y) { return y < 20.0; }));
  EXPECT_EQ(range.above, std::count_if(ys.begin(), ys.end(), [](double y) { return y > 20.0; }));
  EXPECT_GT(range.below, 0);
  EXPECT_GT(range.above, 0);

  // Reruns of the closest sampled points reproduce their recorded values (deterministic backend).
  ASSERT_EQ(a.reruns.size(), 2u);
  for (const auto& r : a.reruns) {
    EXPECT_EQ(r.status, "done");
    EXPECT_EQ(r.rerun.at("y"), r.original.at("y"));
  }
  EXPECT_LE(a.reruns[0].distance, a.reruns[1].distance);

  // The report: files exist; report.json carries the same verification numbers.
  for (const char* f : {"report.json", "report.html", "report/points.csv", "report/accuracy.csv", "report/sobol_y.csv",
                        "report/verification.csv", "report/fe_vs_surrogate_y.csv", "report/near_optimal.csv"})
    EXPECT_TRUE(fs::exists(dir / "out" / f)) << f;
  const auto j = nlohmann::json::parse(slurp(dir / "out" / "report.json"));
  EXPECT_EQ(j.at("analysis").at("verification").back().at("f_fm").get<double>(), last.f_fm);
  EXPECT_EQ(j.at("points").at("failed"), 0);
  EXPECT_EQ(j.at("analysis").at("ranges").at(0).at("max").get<double>(), range.max);
  EXPECT_EQ(j.at("analysis").at("ranges").at(0).at("above").get<int>(), range.above);
  // The HTML's verification table names the verified design's coordinates and its backend value.
  const std::string page = slurp(dir / "out" / "report.html");
  auto td = [](double v) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "<td>%.5g</td>", v);
    return std::string(buf);
  };
  const std::size_t table = page.find("Verification (paper Table 6)");
  ASSERT_NE(table, std::string::npos);
  for (const auto& [name, value] : last.point) EXPECT_NE(page.find(td(value), table), std::string::npos) << name;
  EXPECT_NE(page.find(td(last.actual.at("y")), table), std::string::npos);
  EXPECT_NE(page.find("Verified design: point " + std::to_string(last.point_id)), std::string::npos);
  EXPECT_NE(page.find("Responses over the design points"), std::string::npos);

  // A second run recomputes nothing and leaves the numbers as they are.
  const std::string before = slurp(dir / "out" / "report" / "verification.csv");
  const auto again = study::run_study(def, options);
  EXPECT_EQ(again.evaluated, 0);
  EXPECT_EQ(slurp(dir / "out" / "report" / "verification.csv"), before);
  // `study report DIR` rebuilds the same tables from the database.
  fs::remove_all(dir / "out" / "report");
  study::rebuild_report(dir / "out");
  EXPECT_EQ(slurp(dir / "out" / "report" / "verification.csv"), before);
  fs::remove_all(dir);
}

TEST(StudyEndToEnd, FailedPointsAreRetriedRecordedAndExcluded) {
  const fs::path dir = temp_dir("failing");
  // A solver that fails (exit 2) whenever x > 0.8, on every attempt; otherwise y = 3x + 1.
  std::ofstream(dir / "solver.sh") << "x=$(cat x.txt)\n"
                                      "if awk -v x=\"$x\" 'BEGIN{exit !(x > 0.8)}'; then echo diverged >&2; exit 2; fi\n"
                                      "awk -v x=\"$x\" 'BEGIN{printf \"y = %.17g\\n\", 3*x+1}' > responses.txt\n";
  std::ofstream(dir / "x.txt") << "{{x}}\n";
  std::ofstream(dir / "s.toml") << "[study]\noutput = 'out'\nresponses = ['y']\n[variables]\nx = [0, 1]\n"
                                   "[doe]\nmethod = 'lhs'\npoints = 20\n[backend]\ntype = 'command'\n"
                                   "command = ['sh', '" << (dir / "solver.sh").string() << "']\n"
                                   "templates = ['x.txt']\n[run]\nmax_attempts = 2\n[targets]\ny = 2.5\n"
                                   "[verification]\ntolerance = 1e-6\nbudget = 3\nrerun_closest = 0\n"
                                   "[sobol]\nenabled = false\n";
  const auto def = study::load_study(dir / "s.toml");
  study::RunOptions options;
  options.jobs = 2;
  options.progress = 0;
  const auto summary = study::run_study(def, options);
  const auto store = study::Store::open_existing(dir / "out");
  int failed = 0;
  for (const auto& p : store.points())
    if (p.stage == "doe" && p.values.at("x") > 0.8) {
      EXPECT_EQ(p.status, study::PointStatus::failed);
      EXPECT_EQ(p.attempts, 2);
      EXPECT_NE(p.message.find("exit status 2"), std::string::npos) << p.message;
      ++failed;
    } else if (p.stage == "doe") {
      EXPECT_EQ(p.status, study::PointStatus::done);
      EXPECT_DOUBLE_EQ(p.responses.at("y"), 3 * p.values.at("x") + 1);
    }
  EXPECT_EQ(failed, 4);  // an LHS of 20 points puts exactly 4 in (0.8, 1]
  EXPECT_EQ(summary.failed, failed);
  const auto a = study::assemble(store, study::prepare(def).definition);
  EXPECT_EQ(a.failed_points, failed);
  ASSERT_NE(a.fit("y"), nullptr);
  EXPECT_EQ(a.fit("y")->accuracy.n_points, 16 + static_cast<int>(a.verification.size()));
  // y = 3x + 1 = 2.5 at x = 0.5: the linear tail of the RBF reproduces a linear response.
  ASSERT_FALSE(a.verification.empty());
  EXPECT_NEAR(a.verification.back().point.at("x"), 0.5, 1e-6);
  EXPECT_TRUE(a.verified);
  const std::string failed_csv = slurp(dir / "out" / "report" / "failed.csv");
  EXPECT_NE(failed_csv.find("exit status 2"), std::string::npos);

  // The solver is mended. A plain rerun leaves the failed points alone (no attempts left);
  // --retry-failed gives each of them max_attempts more, and they succeed at the first.
  std::ofstream(dir / "solver.sh") << "x=$(cat x.txt)\n"
                                      "awk -v x=\"$x\" 'BEGIN{printf \"y = %.17g\\n\", 3*x+1}' > responses.txt\n";
  options.analysis = false;
  EXPECT_EQ(study::run_study(def, options).evaluated, 0);
  options.retry_failed = true;
  EXPECT_EQ(study::run_study(def, options).evaluated, failed);
  int reopened = 0;
  for (const auto& p : study::Store::open_existing(dir / "out").points())
    if (p.stage == "doe" && p.values.at("x") > 0.8) {
      EXPECT_EQ(p.status, study::PointStatus::done);
      EXPECT_EQ(p.attempts, 3);
      EXPECT_DOUBLE_EQ(p.responses.at("y"), 3 * p.values.at("x") + 1);
      ++reopened;
    }
  EXPECT_EQ(reopened, failed);
  EXPECT_EQ(study::run_study(def, options).evaluated, 0);  // nothing is left to retry
  fs::remove_all(dir);
}

TEST(StudyEndToEnd, AugmentImportsFinishedPointsAndFillsAroundThem) {
  const fs::path dir = temp_dir("augment");
  // Five earlier evaluations with deliberately "foreign" responses (y = 100 + row): if the study
  // re-evaluated them with the function, the stored values would change.
  {
    std::ofstream csv(dir / "earlier.csv");
    csv << "x1,x2,x3,y\n";
    for (int i = 0; i < 5; ++i) csv << -2.5 + i << "," << 0.3 * i << "," << 1.0 - 0.4 * i << "," << 100 + i << "\n";
  }
  std::ofstream(dir / "s.toml") << "[study]\noutput = 'out'\n[doe]\nmethod = 'lhs'\npoints = 12\nseed = 4\n"
                                   "augment = 'earlier.csv'\n[backend]\ntype = 'analytic'\nfunction = 'ishigami'\n"
                                   "[verification]\nbudget = 0\n[sobol]\nenabled = false\n";
  const auto def = study::load_study(dir / "s.toml");
  study::RunOptions options;
  options.progress = 0;
  options.analysis = false;
  const auto summary = study::run_study(def, options);
  EXPECT_EQ(summary.evaluated, 12);  // only the new points
  const auto store = study::Store::open_existing(dir / "out");
  const auto points = store.points();
  ASSERT_EQ(points.size(), 17u);
  fe_backend::AnalyticBackend ishigami(fe_backend::parse_analytic_spec("ishigami"));
  int imported = 0;
  std::vector<double> x1_new;
  for (const auto& p : points) {
    EXPECT_EQ(p.status, study::PointStatus::done);
    if (p.stage == "import") {
      EXPECT_EQ(p.responses.at("y"), 100.0 + p.iteration);
      EXPECT_EQ(p.values.at("x1"), -2.5 + p.iteration);
      EXPECT_EQ(p.attempts, 0);
      ++imported;
    } else {
      EXPECT_EQ(p.stage, "doe");
      EXPECT_EQ(p.responses.at("y"), ishigami.evaluate(p.values).responses.at("y"));
      x1_new.push_back(p.values.at("x1"));
    }
  }
  EXPECT_EQ(imported, 5);
  // The new points are a Latin hypercube of 12 in x1: one per stratum of width 2 pi / 12.
  std::vector<int> strata(12, 0);
  for (double x : x1_new) ++strata[std::min(11, static_cast<int>((x + M_PI) / (2 * M_PI) * 12))];
  for (int s : strata) EXPECT_EQ(s, 1);
  // A row outside the bounds is an error naming the file and the row, before any evaluation.
  std::ofstream(dir / "bad.csv") << "x1,x2,x3\n0,0,0\n0,9,0\n";
  std::ofstream(dir / "bad.toml") << "[study]\noutput = 'bad-out'\n[doe]\npoints = 4\naugment = 'bad.csv'\n"
                                     "[backend]\ntype = 'analytic'\nfunction = 'ishigami'\n";
  try {
    study::run_study(study::load_study(dir / "bad.toml"), options);
    FAIL() << "accepted a design row outside the bounds";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv: row 2, column x2"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "bad-out"));
  fs::remove_all(dir);
}
