// Backends: analytic functions (values, gradients, reference indices), make_backend, batch command.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include "doe/sobol_sequence.hpp"
#include "fe_backend/analytic.hpp"
#include "fe_backend/batch_command.hpp"
#include "fe_backend/registry.hpp"

namespace fb = prestretch::fe_backend;
namespace fs = std::filesystem;

namespace {

fs::path fresh_dir(const std::string& tag) {
  const fs::path d = fs::temp_directory_path() / ("prestretch-test-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), {}};
}

}  // namespace

TEST(AnalyticBackend, IshigamiValuesAndPublishedIndices) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  ASSERT_EQ(b.variables().size(), 3u);
  EXPECT_DOUBLE_EQ(b.variables()[0].lower, -std::numbers::pi);
  // f(π/2, π/2, 1) = 1 + 7 + 0.1
  auto e = b.evaluate({{"x1", std::numbers::pi / 2}, {"x2", std::numbers::pi / 2}, {"x3", 1.0}});
  ASSERT_EQ(e.status, fb::Status::ok);
  EXPECT_NEAR(e.responses.at("y"), 8.1, 1e-12);
  // Published values (e.g. Saltelli et al. 2010 / Marrel et al. 2009): S = 0.3139, 0.4424, 0;
  // T = 0.5576, 0.4424, 0.2437; V = 13.8446.
  const auto r = fb::ishigami_indices();
  EXPECT_NEAR(r.first[0], 0.3139, 1e-4);
  EXPECT_NEAR(r.first[1], 0.4424, 1e-4);
  EXPECT_EQ(r.first[2], 0.0);
  EXPECT_NEAR(r.total[0], 0.5576, 1e-4);
  EXPECT_NEAR(r.total[2], 0.2437, 1e-4);
  EXPECT_NEAR(r.variance, 13.8446, 1e-4);
}

TEST(AnalyticBackend, ReferenceVarianceMatchesQuasiMonteCarlo) {
  // Independent check of the closed forms: the variance of each function over its box by
  // 2^16 scrambled Sobol' points (error ~1e-3 relative).
  for (const char* spec : {"ishigami", "sobol-g:a=0,1,4.5,9,99", "friedman"}) {
    fb::AnalyticBackend b(fb::parse_analytic_spec(spec));
    const auto vars = b.variables();
    const auto u = prestretch::doe::sobol_sequence(1 << 16, b.dimensions(), true, 7);
    const auto X = prestretch::doe::to_physical(u, vars);
    Eigen::VectorXd y(X.rows());
    for (Eigen::Index i = 0; i < X.rows(); ++i) y[i] = b.value(X.row(i).transpose());
    const double var = (y.array() - y.mean()).square().mean();
    const auto ref = fb::reference_indices(b.spec());
    EXPECT_NEAR(var / ref.variance, 1.0, 5e-3) << spec;
  }
}

TEST(AnalyticBackend, SobolGAndFriedmanIndices) {
  // G with a = (0, 1, 4.5, 9, 99): V_i = 1/(3(1+a_i)²): S_1 = (1/3)/V with V = Π(1+V_i) − 1.
  const auto g = fb::sobol_g_indices({0, 1, 4.5, 9, 99});
  const double v = (1 + 1.0 / 3) * (1 + 1.0 / 12) * (1 + 1.0 / (3 * 5.5 * 5.5)) * (1 + 1.0 / 300) *
                       (1 + 1.0 / 30000) - 1;
  EXPECT_NEAR(g.first[0], (1.0 / 3) / v, 1e-14);
  for (int i = 0; i < 5; ++i) EXPECT_GE(g.total[i], g.first[i]);
  EXPECT_LT(g.first.sum(), 1.0);
  // Friedman: additive in x3, x4, x5 (S = T); x1 and x2 symmetric; all shares positive.
  const auto f = fb::friedman_indices();
  for (int i = 2; i < 5; ++i) EXPECT_DOUBLE_EQ(f.first[i], f.total[i]);
  EXPECT_DOUBLE_EQ(f.first[0], f.first[1]);
  EXPECT_GT(f.total[0], f.first[0]);
  // Brute force V1 = Var(E[g | x1]) by a 2000 x 2000 midpoint rule on g = 10 sin(π x1 x2).
  const int n = 2000;
  double eg = 0, em2 = 0;
  for (int i = 0; i < n; ++i) {
    const double x1 = (i + 0.5) / n;
    double m = 0;
    for (int j = 0; j < n; ++j) m += 10 * std::sin(std::numbers::pi * x1 * (j + 0.5) / n);
    m /= n;
    eg += m / n;
    em2 += m * m / n;
  }
  EXPECT_NEAR(f.first[0] * f.variance, em2 - eg * eg, 1e-5);
  EXPECT_NEAR(f.first[3] * f.variance, 100.0 / 12.0, 1e-12);
}

TEST(AnalyticBackend, GradientMatchesFiniteDifferences) {
  std::mt19937_64 rng(3);
  for (const char* spec : {"ishigami", "sobol-g:a=0,1,4.5", "friedman"}) {
    fb::AnalyticBackend b(fb::parse_analytic_spec(spec));
    const auto vars = b.variables();
    for (int trial = 0; trial < 5; ++trial) {
      Eigen::VectorXd x(b.dimensions());
      for (int j = 0; j < b.dimensions(); ++j)
        x[j] = std::uniform_real_distribution<double>(vars[j].lower, vars[j].upper)(rng);
      const Eigen::VectorXd g = b.gradient(x);
      for (int j = 0; j < b.dimensions(); ++j) {
        const double h = 1e-6;
        Eigen::VectorXd xp = x, xm = x;
        xp[j] += h;
        xm[j] -= h;
        EXPECT_NEAR(g[j], (b.value(xp) - b.value(xm)) / (2 * h), 1e-6 * (1 + std::abs(g[j]))) << spec << " j=" << j;
      }
    }
  }
}

TEST(AnalyticBackend, MissingVariableFailsWithReason) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("friedman"));
  auto e = b.evaluate({{"x1", 0.1}, {"x2", 0.2}});
  EXPECT_EQ(e.status, fb::Status::failed);
  EXPECT_NE(e.message.find("x3"), std::string::npos);
}

TEST(MakeBackend, UnknownSchemeOrFunctionListsTheValidOnes) {
  try {
    fb::make_backend("abaqus:job.inp");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("abaqus:job.inp"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("analytic:ishigami"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("batch:"), std::string::npos);
  }
  try {
    fb::make_backend("analytic:rosenbrock");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rosenbrock"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("friedman"), std::string::npos);
  }
  EXPECT_THROW(fb::make_backend("analytic:sobol-g:a=1,x"), std::invalid_argument);
  EXPECT_THROW(fb::make_backend("analytic:sobol-g:a=1,-2"), std::invalid_argument);
  EXPECT_THROW(fb::make_backend("batch:'prog {in}'"), std::invalid_argument);  // no {out}
  EXPECT_THROW(fb::make_backend("batch:'prog \"{in} {out}'"), std::invalid_argument);  // unbalanced
  auto g = fb::make_backend("analytic:sobol-g:a=0,1,4.5");
  EXPECT_EQ(g->variables().size(), 3u);
}

TEST(BatchCommand, WordSplittingHasNoShellSemantics) {
  const auto w = fb::split_command_words(R"(prog "a b" 'c;d' e\ f $HOME `x` {in})");
  ASSERT_EQ(w.size(), 7u);
  EXPECT_EQ(w[1], "a b");
  EXPECT_EQ(w[2], "c;d");
  EXPECT_EQ(w[3], "e f");
  EXPECT_EQ(w[4], "$HOME");
  EXPECT_EQ(w[5], "`x`");
}

TEST(BatchCommand, RunsProgramOnceAndArgumentsStayLiteral) {
  const fs::path dir = fresh_dir("batch");
  const fs::path prog = dir / "prog.sh";
  {
    std::ofstream p(prog);
    p << "#!/bin/sh\n"
         "printf '%s\\n' \"$1\" >> '" << (dir / "args.txt").string() << "'\n"
         "awk -F, 'NR==1{print \"y,x1,z\"; next} {printf \"%.17g,%.17g,%.17g\\n\", $1+2*$2, $1, $1*$2}' \"$2\" > \"$3\"\n";
  }
  fs::permissions(prog, fs::perms::owner_all);
  const fs::path pwned = dir / "pwned";
  auto backend = fb::make_backend("batch:'" + prog.string() + " \"; touch " + pwned.string() + "\" {in} {out}'");
  std::vector<fb::NamedValues> pts = {{{"x1", 1.0}, {"x2", 2.0}}, {{"x1", 0.25}, {"x2", -1.0}}, {{"x1", 3.0}, {"x2", 0.5}}};
  const auto ev = backend->evaluate_batch(pts);
  ASSERT_EQ(ev.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    ASSERT_EQ(ev[i].status, fb::Status::ok) << ev[i].message;
    EXPECT_DOUBLE_EQ(ev[i].responses.at("y"), pts[i].at("x1") + 2 * pts[i].at("x2"));
    EXPECT_DOUBLE_EQ(ev[i].responses.at("z"), pts[i].at("x1") * pts[i].at("x2"));
    EXPECT_EQ(ev[i].responses.count("x1"), 0u);  // echoed input column is not a response
  }
  EXPECT_EQ(backend->responses(), (std::vector<std::string>{"y", "z"}));
  EXPECT_EQ(slurp(dir / "args.txt"), "; touch " + pwned.string() + "\n");  // one run, literal argument
  EXPECT_FALSE(fs::exists(pwned));
  fs::remove_all(dir);
}

TEST(BatchCommand, ShellOnlyWhenAskedFor) {
  auto backend = fb::make_backend("batch:sh:'awk -F, \"NR==1{print \\\"s\\\"; next} {print \\$1+\\$2}\" {in} > {out}'");
  const auto ev = backend->evaluate_batch({{{"a", 1.5}, {"b", 2.0}}, {{"a", -1.0}, {"b", 4.0}}});
  ASSERT_EQ(ev[0].status, fb::Status::ok) << ev[0].message;
  EXPECT_DOUBLE_EQ(ev[0].responses.at("s"), 3.5);
  EXPECT_DOUBLE_EQ(ev[1].responses.at("s"), 3.0);
}

TEST(BatchCommand, FailingProgramFailsEveryPointWithTheReason) {
  std::vector<fb::NamedValues> pts = {{{"x", 1.0}}, {{"x", 2.0}}};
  {
    auto b = fb::make_backend("batch:'sh -c \"echo solver diverged >&2; exit 3\" sh {in} {out}'");
    for (const auto& e : b->evaluate_batch(pts)) {
      EXPECT_EQ(e.status, fb::Status::failed);
      EXPECT_NE(e.message.find("status 3"), std::string::npos) << e.message;
      EXPECT_NE(e.message.find("solver diverged"), std::string::npos) << e.message;
      EXPECT_NE(e.diagnostics.at("stderr").get<std::string>().find("solver diverged"), std::string::npos);
    }
  }
  {
    auto b = fb::make_backend("batch:'/nonexistent/solver {in} {out}'");
    for (const auto& e : b->evaluate_batch(pts)) {
      EXPECT_EQ(e.status, fb::Status::failed);
      EXPECT_NE(e.message.find("cannot execute"), std::string::npos) << e.message;
    }
  }
  {  // exit 0 but one row short
    auto b = fb::make_backend("batch:'sh -c \"printf \\\"y\\\\n1\\\\n\\\" > $2\" sh {in} {out}'");
    for (const auto& e : b->evaluate_batch(pts)) {
      EXPECT_EQ(e.status, fb::Status::failed);
      EXPECT_NE(e.message.find("1 rows, expected one per point (2)"), std::string::npos) << e.message;
    }
  }
  {  // exit 0, no output at all
    auto b = fb::make_backend("batch:'true {in} {out}'");
    const auto ev = b->evaluate_batch(pts);
    EXPECT_EQ(ev[0].status, fb::Status::failed);
    EXPECT_NE(ev[0].message.find("no output file"), std::string::npos) << ev[0].message;
  }
  {  // time-out
    auto opts = fb::parse_batch_spec("'sh -c \"sleep 10\" sh {in} {out}'");
    opts.timeout_seconds = 0.2;
    fb::BatchCommandBackend b(opts);
    const auto t0 = std::chrono::steady_clock::now();
    const auto ev = b.evaluate_batch(pts);
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
    EXPECT_EQ(ev[1].status, fb::Status::failed);
    EXPECT_NE(ev[1].message.find("time-out"), std::string::npos) << ev[1].message;
  }
}

#include "fe_backend/surrogate_backend.hpp"
#include "surrogate/rbf.hpp"

TEST(ModelBackend, PredictsWhatTheRbfModelPredicts) {
  // Fit on 40 random points of a smooth function, save, load through make_backend("model:...").
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::vector<prestretch::doe::Variable> vars = {{"p", 0.05, 0.45}, {"q", -1.0, 2.0}};
  Eigen::MatrixXd X(40, 2);
  Eigen::VectorXd y(40);
  for (int i = 0; i < 40; ++i) {
    X(i, 0) = 0.05 + 0.4 * U(rng);
    X(i, 1) = -1.0 + 3.0 * U(rng);
    y[i] = std::sin(8 * X(i, 0)) + X(i, 1) * X(i, 1);
  }
  const auto model = prestretch::surrogate::fit_rbf(X, y, vars, "r");
  const fs::path dir = fresh_dir("model");
  const fs::path file = dir / "model.json";
  model.save(file);
  auto backend = fb::make_backend("model:" + file.string());
  EXPECT_EQ(backend->responses(), std::vector<std::string>{"r"});
  ASSERT_EQ(backend->variables().size(), 2u);
  EXPECT_EQ(backend->variables()[1].name, "q");
  std::vector<fb::NamedValues> pts;
  for (int i = 0; i < 5; ++i) pts.push_back({{"p", 0.05 + 0.1 * i}, {"q", -1.0 + 0.7 * i}});
  pts.push_back({{"p", 0.9}, {"q", 0.0}});  // outside the box: extrapolated, flagged
  const auto ev = backend->evaluate_batch(pts);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    ASSERT_EQ(ev[i].status, fb::Status::ok);
    const Eigen::Vector2d x(pts[i].at("p"), pts[i].at("q"));
    EXPECT_DOUBLE_EQ(ev[i].responses.at("r"), model.predict(Eigen::VectorXd(x)));
  }
  EXPECT_FALSE(ev[0].diagnostics.at("extrapolated").get<bool>());
  EXPECT_TRUE(ev[5].diagnostics.at("extrapolated").get<bool>());
  const auto one = backend->evaluate({{"p", 0.2}, {"q", 0.3}});
  EXPECT_DOUBLE_EQ(one.responses.at("r"), model.predict(Eigen::VectorXd(Eigen::Vector2d(0.2, 0.3))));
  EXPECT_EQ(backend->evaluate({{"p", 0.2}}).status, fb::Status::failed);
  // A missing file: invalid_argument naming it.
  try {
    fb::make_backend("model:" + (dir / "nope.json").string());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("nope.json"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}
