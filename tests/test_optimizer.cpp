// SLSQP multistart on problems with known optima (closed forms and hand-computed KKT points).
#include <gtest/gtest.h>

#include <cmath>

#include "optimizer/slsqp.hpp"

namespace po = prestretch::optimizer;
using prestretch::doe::Variable;

namespace {

// Linear responses r = M x + c with exact Jacobian M.
po::Problem linear(std::vector<Variable> vars, std::vector<std::string> responses, Eigen::MatrixXd M, Eigen::VectorXd c) {
  po::Problem p;
  p.variables = std::move(vars);
  p.responses = std::move(responses);
  p.evaluate = [M, c](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
    v = M * x + c;
    if (J) *J = M;
  };
  return p;
}

}  // namespace

TEST(Optimizer, ParseTargetAndConstraint) {
  const auto t = po::parse_target("y=0.519");
  EXPECT_EQ(t.response, "y");
  EXPECT_DOUBLE_EQ(t.value, 0.519);
  EXPECT_DOUBLE_EQ(t.weight, 1.0);
  const auto w = po::parse_target(" rom = -2.5e1:3 ");
  EXPECT_EQ(w.response, "rom");
  EXPECT_DOUBLE_EQ(w.value, -25.0);
  EXPECT_DOUBLE_EQ(w.weight, 3.0);
  for (const char* bad : {"y", "=1", "y=", "y=abc", "y=1:0", "y=1:-2", "y=nan"})
    EXPECT_THROW(po::parse_target(bad), std::invalid_argument) << bad;
  const auto c = po::parse_constraint("y<=3");
  EXPECT_EQ(c.kind, po::ConstraintKind::less_equal);
  EXPECT_DOUBLE_EQ(c.bound, 3.0);
  EXPECT_EQ(po::parse_constraint("z >= -1").kind, po::ConstraintKind::greater_equal);
  for (const char* bad : {"y<3", "<=3", "y<=x"}) EXPECT_THROW(po::parse_constraint(bad), std::invalid_argument) << bad;
}

TEST(Optimizer, TwoTargetsLinearSystemSolvedExactly) {
  // r1 = x1 + x2, r2 = x1 − 2 x2; targets 1 and −0.5 → x = (0.5, 0.5) (solve the 2x2 system).
  Eigen::MatrixXd M(2, 2);
  M << 1, 1, 1, -2;
  auto p = linear({{"a", -2, 2}, {"b", -2, 2}}, {"r1", "r2"}, M, Eigen::Vector2d::Zero());
  po::OptimizeOptions o;
  o.starts = 4;
  o.near_optimal_samples = 0;
  const auto s = po::optimize(p, {{"r1", 1.0}, {"r2", -0.5}}, {}, o);
  EXPECT_NEAR(s.best.at("a"), 0.5, 1e-6);
  EXPECT_NEAR(s.best.at("b"), 0.5, 1e-6);
  EXPECT_LT(s.objective, 1e-6);
  EXPECT_EQ(s.optima.size(), 1u);  // every start converges to the unique solution and is merged
}

TEST(Optimizer, QuadraticResponseKnownMinimum) {
  // One response r = (x − 0.3)² + 2 (y + 0.2)² + 1 with target 1: unique minimiser (0.3, −0.2), F = 0.
  po::Problem p;
  p.variables = {{"x", -1, 1}, {"y", -1, 1}};
  p.responses = {"r"};
  p.evaluate = [](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
    v.resize(1);
    v[0] = std::pow(x[0] - 0.3, 2) + 2 * std::pow(x[1] + 0.2, 2) + 1;
    if (J) {
      J->resize(1, 2);
      (*J) << 2 * (x[0] - 0.3), 4 * (x[1] + 0.2);
    }
  };
  po::OptimizeOptions o;
  o.starts = 3;
  o.near_optimal_samples = 0;
  const auto s = po::optimize(p, {{"r", 1.0}}, {}, o);
  // G = (r − 1)² is quartic at the minimum: x is found to ~sqrt(F).
  EXPECT_LT(s.objective, 1e-6);
  EXPECT_NEAR(s.best.at("x"), 0.3, 2e-3);
  EXPECT_NEAR(s.best.at("y"), -0.2, 2e-3);
}

TEST(Optimizer, BoundActiveOptimum) {
  // r = x1 + x2 on [0,1]², target 5 unreachable: optimum at the corner (1, 1), F = 3.
  Eigen::MatrixXd M(1, 2);
  M << 1, 1;
  auto p = linear({{"x1", 0, 1}, {"x2", 0, 1}}, {"r"}, M, Eigen::VectorXd::Zero(1));
  po::OptimizeOptions o;
  o.near_optimal_samples = 0;
  const auto s = po::optimize(p, {{"r", 5.0}}, {}, o);
  EXPECT_NEAR(s.best.at("x1"), 1.0, 1e-9);
  EXPECT_NEAR(s.best.at("x2"), 1.0, 1e-9);
  EXPECT_NEAR(s.objective, 3.0, 1e-9);
}

TEST(Optimizer, ConstrainedKktPointByHand) {
  // Responses r1 = x1, r2 = x2, s = x1 + x2; targets r1 = 1 (w 1), r2 = 1 (w 3); constraint s <= 1.
  // KKT of min (x1 − 1)² + 3 (x2 − 1)² s.t. x1 + x2 = 1: 2(x1 − 1) + μ = 0, 6(x2 − 1) + μ = 0
  // → x1 − 1 = 3 (x2 − 1) → x2 = 3/4, x1 = 1/4, μ = 3/2 > 0 (active). F = 3/4 + 3·1/4 = 1.5.
  Eigen::MatrixXd M(3, 2);
  M << 1, 0, 0, 1, 1, 1;
  auto p = linear({{"x1", -3, 3}, {"x2", -3, 3}}, {"r1", "r2", "s"}, M, Eigen::Vector3d::Zero());
  po::OptimizeOptions o;
  o.near_optimal_samples = 0;
  const auto s = po::optimize(p, {{"r1", 1.0, 1.0}, {"r2", 1.0, 3.0}}, {po::parse_constraint("s<=1")}, o);
  EXPECT_TRUE(s.feasible);
  EXPECT_NEAR(s.best.at("x1"), 0.25, 1e-6);
  EXPECT_NEAR(s.best.at("x2"), 0.75, 1e-6);
  EXPECT_NEAR(s.objective, 1.5, 1e-6);
  EXPECT_LE(s.best_responses.at("s"), 1.0 + 1e-8);
  // The >= form: s >= 3 with targets at the origin: projection of (0, 0) on x1 + x2 = 3 with weights
  // (1, 3): x1 = 3 x2, 4 x2 = 3 → (2.25, 0.75), F = 2.25 + 3·0.75 = 4.5.
  const auto g = po::optimize(p, {{"r1", 0.0, 1.0}, {"r2", 0.0, 3.0}}, {po::parse_constraint("s>=3")}, o);
  EXPECT_NEAR(g.best.at("x1"), 2.25, 1e-6);
  EXPECT_NEAR(g.best.at("x2"), 0.75, 1e-6);
  EXPECT_NEAR(g.objective, 4.5, 1e-6);
}

TEST(Optimizer, DistinctLocalOptimaAreKeptAndDeduplicated) {
  // r = x² on [−2, 2] with target 1: two global optima, x = ±1.
  po::Problem p;
  p.variables = {{"x", -2, 2}};
  p.responses = {"r"};
  p.evaluate = [](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
    v = Eigen::VectorXd::Constant(1, x[0] * x[0]);
    if (J) *J = Eigen::MatrixXd::Constant(1, 1, 2 * x[0]);
  };
  po::OptimizeOptions o;
  o.starts = 8;
  o.near_optimal_samples = 0;
  const auto s = po::optimize(p, {{"r", 1.0}}, {}, o);
  ASSERT_EQ(s.optima.size(), 2u);
  EXPECT_NEAR(std::abs(s.optima[0].point.at("x")), 1.0, 1e-6);
  EXPECT_NEAR(s.optima[0].point.at("x") + s.optima[1].point.at("x"), 0.0, 1e-6);
  EXPECT_LT(s.optima[1].objective, 1e-8);
}

TEST(Optimizer, NearOptimalSetLiesOnTheLine) {
  // r = x1 + x2 on [0,1]², target 1: the optimum is the segment x1 + x2 = 1 (correlation −1,
  // both variables spanning [0, 1]). The band |x1 + x2 − 1| < 1e-3 has area ≈ 2e-3, so ≈ 131 of
  // 65536 points fall in it.
  Eigen::MatrixXd M(1, 2);
  M << 1, 1;
  auto p = linear({{"x1", 0, 1}, {"x2", 0, 1}}, {"r"}, M, Eigen::VectorXd::Zero(1));
  po::OptimizeOptions o;
  o.tolerance = 1e-3;
  const auto s = po::optimize(p, {{"r", 1.0}}, {}, o);
  const auto& no = s.near_optimal;
  EXPECT_EQ(no.samples, 1 << 16);
  EXPECT_GT(no.count, 100);
  EXPECT_LT(no.count, 165);
  for (Eigen::Index i = 0; i < no.points.rows(); ++i) EXPECT_LT(std::abs(no.points.row(i).sum() - 1.0), 1e-3);
  EXPECT_LT(no.correlation(0, 1), -0.9999);
  EXPECT_DOUBLE_EQ(no.correlation(0, 0), 1.0);
  EXPECT_LT(no.ranges(0, 0), 0.02);
  EXPECT_GT(no.ranges(0, 1), 0.98);
  EXPECT_LT(s.objective, 1e-8);
  // Same seed → identical summary (except the wall time).
  auto j1 = s.to_json(), j2 = po::optimize(p, {{"r", 1.0}}, {}, o).to_json();
  j1.erase("seconds");
  j2.erase("seconds");
  EXPECT_EQ(j1.dump(), j2.dump());
}

TEST(Optimizer, BadInputNamesTheProblem) {
  Eigen::MatrixXd M(1, 1);
  M << 1;
  auto p = linear({{"x", 0, 1}}, {"y"}, M, Eigen::VectorXd::Zero(1));
  po::OptimizeOptions o;
  o.near_optimal_samples = 0;
  try {
    po::optimize(p, {{"rom", 0.5}}, {}, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'rom'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("responses: y"), std::string::npos) << e.what();
  }
  EXPECT_THROW(po::optimize(p, {}, {}, o), std::invalid_argument);
  EXPECT_THROW(po::optimize(p, {{"y", 0.5, 0.0}}, {}, o), std::invalid_argument);
  EXPECT_THROW(po::optimize(p, {{"y", 0.5}}, {{"z", po::ConstraintKind::less_equal, 1}}, o), std::invalid_argument);
  auto q = p;
  q.variables = {{"x", 1, 0}};
  EXPECT_THROW(po::optimize(q, {{"y", 0.5}}, {}, o), std::invalid_argument);
  // A model that throws: a clear error, not a crash through the C library.
  auto r = p;
  r.evaluate = [](const Eigen::VectorXd&, Eigen::VectorXd&, Eigen::MatrixXd*) { throw std::runtime_error("boom"); };
  EXPECT_THROW(po::optimize(r, {{"y", 0.5}}, {}, o), std::runtime_error);
}

TEST(Optimizer, BatchEvaluatorGivesTheSameResult) {
  // evaluate_many (used for the candidate and near-optimal samples) must agree with evaluate.
  Eigen::MatrixXd M(1, 2);
  M << 1, 1;
  auto p = linear({{"x1", 0, 1}, {"x2", 0, 1}}, {"r"}, M, Eigen::VectorXd::Zero(1));
  po::OptimizeOptions o;
  o.near_optimal_samples = 4096;
  o.tolerance = 1e-2;
  auto j1 = po::optimize(p, {{"r", 1.0}}, {}, o).to_json();
  int batches = 0;
  p.evaluate_many = [M, &batches](const Eigen::MatrixXd& X) {
    ++batches;
    return Eigen::MatrixXd(X * M.transpose());
  };
  auto j2 = po::optimize(p, {{"r", 1.0}}, {}, o).to_json();
  EXPECT_EQ(batches, 2);  // candidates + near-optimal sample
  j1.erase("seconds");
  j2.erase("seconds");
  EXPECT_EQ(j1.dump(), j2.dump());
}
