// Sobol indices against closed forms (Ishigami, Sobol G, additive functions).
#include <gtest/gtest.h>

#include <cmath>

#include "doe/design.hpp"
#include "fe_backend/analytic.hpp"
#include "sensitivity/sobol.hpp"

namespace fb = prestretch::fe_backend;
namespace ps = prestretch::sensitivity;

namespace {

std::function<Eigen::VectorXd(const Eigen::MatrixXd&)> on_unit_cube(fb::AnalyticBackend& b) {
  return [&b](const Eigen::MatrixXd& u) {
    const Eigen::MatrixXd x = prestretch::doe::to_physical(u, b.variables());
    Eigen::VectorXd y(x.rows());
    for (Eigen::Index i = 0; i < x.rows(); ++i) y[i] = b.value(x.row(i).transpose());
    return y;
  };
}

std::vector<std::string> names(int d) {
  std::vector<std::string> n;
  for (int i = 1; i <= d; ++i) n.push_back("x" + std::to_string(i));
  return n;
}

}  // namespace

TEST(Sobol, IshigamiMatchesClosedForm) {
  // N_b = 4096 (20,480 evaluations). The Monte Carlo standard error of these estimators at this N
  // is ~0.01; the QMC sample does ~3x better (bench_sobol: worst of 10 seeds 0.006), so 0.015.
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  const auto ref = fb::ishigami_indices();
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    ps::SobolOptions o;
    o.evaluations = 20480;
    o.seed = seed;
    const auto r = ps::sobol_indices(on_unit_cube(b), names(3), o);
    EXPECT_EQ(r.evaluations, 20480);
    EXPECT_EQ(r.base_samples, 4096);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(r.first[i], ref.first[i], 0.015) << "seed " << seed << " S" << i + 1;
      EXPECT_NEAR(r.total[i], ref.total[i], 0.015) << "seed " << seed << " T" << i + 1;
    }
    EXPECT_NEAR(r.variance, ref.variance, 0.02 * ref.variance);
    EXPECT_NEAR(r.shares_first.sum(), 1.0, 1e-12);
    EXPECT_NEAR(r.shares_total.sum(), 1.0, 1e-12);
  }
}

TEST(Sobol, BudgetRoundsDownToPowerOfTwo) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  ps::SobolOptions o;
  o.evaluations = 20000;  // 20000 / 5 = 4000 -> 2048
  const auto r = ps::sobol_indices(on_unit_cube(b), names(3), o);
  EXPECT_EQ(r.base_samples, 2048);
  EXPECT_EQ(r.evaluations, 2048 * 5);
}

TEST(Sobol, SobolGMatchesClosedForm) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("sobol-g:a=0,1,4.5,9,99"));
  const auto ref = fb::sobol_g_indices({0, 1, 4.5, 9, 99});
  ps::SobolOptions o;
  o.evaluations = 7 * 4096;
  o.seed = 11;
  const auto r = ps::sobol_indices(on_unit_cube(b), names(5), o);
  // G has kinks (|4x - 2|): QMC helps less; MC standard error at N_b = 4096 is ~0.01.
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(r.first[i], ref.first[i], 0.02) << i;
    EXPECT_NEAR(r.total[i], ref.total[i], 0.02) << i;
  }
  // Ordering of importance is the one of the a's.
  for (int i = 0; i + 1 < 5; ++i) EXPECT_GT(r.total[i], r.total[i + 1]);
}

TEST(Sobol, AdditiveFunctionTotalEqualsFirstAndSumsToOne) {
  // f = x1 + 2 x2 + 3 x3² on [0,1]³: no interactions, so T_i = S_i and Σ S_i = 1.
  // Closed form: V1 = 1/12, V2 = 4/12, V3 = 9 Var(x²) = 9 (1/5 − 1/9) = 0.8.
  auto f = [](const Eigen::MatrixXd& u) {
    return Eigen::VectorXd(u.col(0).array() + 2 * u.col(1).array() + 3 * u.col(2).array().square());
  };
  const double v1 = 1.0 / 12, v2 = 4.0 / 12, v3 = 0.8, v = v1 + v2 + v3;
  ps::SobolOptions o;
  o.evaluations = 5 * 4096;
  const auto r = ps::sobol_indices(f, names(3), o);
  const Eigen::Vector3d truth(v1 / v, v2 / v, v3 / v);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.first[i], truth[i], 0.01);
    EXPECT_NEAR(r.total[i], truth[i], 0.01);
    EXPECT_NEAR(r.total[i] - r.first[i], 0.0, 0.01);
  }
  EXPECT_NEAR(r.first.sum(), 1.0, 0.01);
}

TEST(Sobol, BootstrapIntervalsCoverTheTruthInMostSeeds) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  const auto ref = fb::ishigami_indices();
  int covered = 0, cases = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    ps::SobolOptions o;
    o.evaluations = 5 * 1024;
    o.seed = seed;
    o.bootstrap = 200;
    const auto r = ps::sobol_indices(on_unit_cube(b), names(3), o);
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(r.first_ci(i, 0), r.first_ci(i, 1));
      // The reported estimate lies inside its own interval.
      EXPECT_LE(r.total_ci(i, 0), r.total[i] + 1e-12);
      EXPECT_GE(r.total_ci(i, 1), r.total[i] - 1e-12);
      covered += (r.first_ci(i, 0) <= ref.first[i] && ref.first[i] <= r.first_ci(i, 1));
      covered += (r.total_ci(i, 0) <= ref.total[i] && ref.total[i] <= r.total_ci(i, 1));
      cases += 2;
    }
  }
  // 95 % intervals: expect >= 95 % nominal coverage; the i.i.d. bootstrap is conservative on a
  // QMC sample. Fail only well below nominal (48 of 60 = 80 %).
  EXPECT_GE(covered, 48) << covered << " of " << cases;
}

TEST(Sobol, SameSeedIdenticalDifferentSeedDifferent) {
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  ps::SobolOptions o;
  o.evaluations = 5 * 512;
  o.bootstrap = 50;
  o.seed = 5;
  const auto r1 = ps::sobol_indices(on_unit_cube(b), names(3), o);
  const auto r2 = ps::sobol_indices(on_unit_cube(b), names(3), o);
  EXPECT_EQ(r1.to_json().dump(), r2.to_json().dump());
  o.seed = 6;
  const auto r3 = ps::sobol_indices(on_unit_cube(b), names(3), o);
  EXPECT_NE(r1.first, r3.first);
}

TEST(Sobol, SecondOrderIshigami) {
  // Only x1 and x3 interact: S_13 = V13 / V = T3 (closed form), S_12 = S_23 = 0.
  fb::AnalyticBackend b(fb::parse_analytic_spec("ishigami"));
  const auto ref = fb::ishigami_indices();
  ps::SobolOptions o;
  o.evaluations = 8 * 4096;
  o.second_order = true;
  const auto r = ps::sobol_indices(on_unit_cube(b), names(3), o);
  EXPECT_EQ(r.evaluations, 8 * 4096);
  EXPECT_NEAR(r.second(0, 2), ref.total[2], 0.02);
  EXPECT_NEAR(r.second(0, 1), 0.0, 0.02);
  EXPECT_NEAR(r.second(1, 2), 0.0, 0.02);
  EXPECT_EQ(r.second(0, 2), r.second(2, 0));
  EXPECT_TRUE(r.to_json().contains("second"));
}

TEST(Sobol, EstimatorsOnHandComputedOutputs) {
  // N = 2, d = 1: fA = (1, 3), fB = (2, 4), fAB = (2, 5).
  // Pooled mean 2.5, variance (1+9+4+16)/4 − 6.25 = 1.25. Jansen T = <(fA − fAB)²>/2/V = ((1 + 4)/2)/2/1.25 = 1.
  // Janon S on (fB, fAB): m = (2+2+4+5)/4 = 3.25, <y y'> = (4 + 20)/2 = 12, <(y²+y'²)/2> = (4+4+16+25)/4 = 12.25
  // S = (12 − 10.5625) / (12.25 − 10.5625) = 1.4375 / 1.6875.
  Eigen::VectorXd fA(2), fB(2);
  fA << 1, 3;
  fB << 2, 4;
  Eigen::MatrixXd fAB(2, 1);
  fAB << 2, 5;
  const auto e = ps::sobol_estimates(fA, fB, fAB);
  EXPECT_DOUBLE_EQ(e.variance, 1.25);
  EXPECT_DOUBLE_EQ(e.total[0], 1.0);
  EXPECT_DOUBLE_EQ(e.first[0], 1.4375 / 1.6875);
  // Saltelli 2010: <fB (fAB − fA)> / V = (2·1 + 4·2)/2 / 1.25 = 4.
  const auto s = ps::sobol_estimates(fA, fB, fAB, ps::FirstOrderEstimator::saltelli2010);
  EXPECT_DOUBLE_EQ(s.first[0], 4.0);
}

TEST(Sobol, BadInput) {
  auto f = [](const Eigen::MatrixXd& u) { return Eigen::VectorXd(u.col(0)); };
  ps::SobolOptions o;
  o.evaluations = 9;  // d = 3: need 10
  EXPECT_THROW(ps::sobol_indices(f, names(3), o), std::invalid_argument);
  o.evaluations = 1000;
  EXPECT_THROW(ps::sobol_indices(f, {}, o), std::invalid_argument);
  o.confidence = 1.5;
  EXPECT_THROW(ps::sobol_indices(f, names(2), o), std::invalid_argument);
  o.confidence = 0.95;
  auto wrong_size = [](const Eigen::MatrixXd&) { return Eigen::VectorXd(Eigen::VectorXd::Zero(3)); };
  EXPECT_THROW(ps::sobol_indices(wrong_size, names(2), o), std::runtime_error);
  auto nan = [](const Eigen::MatrixXd& u) {
    Eigen::VectorXd y = u.col(0);
    y[7] = std::nan("");
    return y;
  };
  try {
    ps::sobol_indices(nan, names(2), o);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("point 7"), std::string::npos) << e.what();
  }
  // A constant output: NaN indices and a warning, not garbage.
  auto constant = [](const Eigen::MatrixXd& u) { return Eigen::VectorXd(Eigen::VectorXd::Constant(u.rows(), 2.0)); };
  const auto r = ps::sobol_indices(constant, names(2), o);
  EXPECT_TRUE(std::isnan(r.first[0]));
  EXPECT_FALSE(r.warnings.empty());
}

TEST(Sobol, FriedmanMatchesQuadratureReference) {
  // Friedman #1: additive in x3..x5 (S = T there) with the x1-x2 interaction; reference from
  // Gauss-Legendre quadrature of the closed-form conditional means (fe_backend/analytic.cpp).
  fb::AnalyticBackend b(fb::parse_analytic_spec("friedman"));
  const auto ref = fb::friedman_indices();
  ps::SobolOptions o;
  o.evaluations = 7 * 4096;
  o.seed = 4;
  const auto r = ps::sobol_indices(on_unit_cube(b), names(5), o);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(r.first[i], ref.first[i], 0.01) << i;
    EXPECT_NEAR(r.total[i], ref.total[i], 0.01) << i;
  }
}
