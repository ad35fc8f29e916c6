// DOE sampling and metrics against independent references: stratification counts, brute-force
// phi_p, hand-computed and integral-definition centred L2 discrepancy, enumeration of factorials.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "doe/metrics.hpp"
#include "doe/phi_p.hpp"
#include "doe/sampling.hpp"
#include "doe/sobol_sequence.hpp"

namespace doe = prestretch::doe;

namespace {

// Column k has exactly one point in each stratum [s/n, (s+1)/n).
void expect_latin(const Eigen::MatrixXd& x, const std::string& what) {
  const auto n = x.rows();
  for (Eigen::Index k = 0; k < x.cols(); ++k) {
    std::vector<int> count(static_cast<std::size_t>(n), 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      ASSERT_GE(x(i, k), 0.0) << what;
      ASSERT_LT(x(i, k), 1.0) << what;
      ++count[static_cast<std::size_t>(std::floor(x(i, k) * static_cast<double>(n)))];
    }
    for (Eigen::Index s = 0; s < n; ++s) ASSERT_EQ(count[s], 1) << what << ": column " << k << " stratum " << s;
  }
}

// phi_p by the definition, over pairs that are not both among the first `fixed` rows.
double brute_phi_p(const Eigen::MatrixXd& x, double p, int fixed = 0) {
  double s = 0;
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = std::max<Eigen::Index>(i + 1, fixed); j < x.rows(); ++j)
      s += std::pow((x.row(i) - x.row(j)).norm(), -p);
  return std::pow(s, 1.0 / p);
}

double brute_min_distance(const Eigen::MatrixXd& x) {
  double best = INFINITY;
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = 0; j < x.rows(); ++j)
      if (i != j) best = std::min(best, std::sqrt((x.row(i) - x.row(j)).squaredNorm()));
  return best;
}

// Smallest distance from any of the rows [first, n) to any other row.
double min_distance_of_new(const Eigen::MatrixXd& x, Eigen::Index first) {
  double best = INFINITY;
  for (Eigen::Index i = first; i < x.rows(); ++i)
    for (Eigen::Index j = 0; j < x.rows(); ++j)
      if (i != j) best = std::min(best, (x.row(i) - x.row(j)).norm());
  return best;
}

doe::Options maximin(int points, int iterations, std::uint64_t seed = 1) {
  doe::Options o;
  o.method = doe::Method::maximin_lhs;
  o.points = points;
  o.max_iterations = iterations;
  o.seed = seed;
  o.time_limit_seconds = 60;  // the iteration budget ends first: deterministic
  return o;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

// ---------------------------------------------------------------- metrics

TEST(DoeMetrics, CentredL2DiscrepancyHandComputed) {
  // One point at the centre of [0,1]: CD2^2 = 13/12 - 2 + 1 = 1/12 (also from the definition:
  // 2 * integral_0^1/2 x^2 dx).
  Eigen::MatrixXd one(1, 1);
  one << 0.5;
  EXPECT_NEAR(doe::centered_l2_discrepancy(one), std::sqrt(1.0 / 12.0), 1e-15);
  // (1/4, 1/4) and (3/4, 3/4): |z| = 1/4 everywhere.
  // single terms 1 + 1/8 - 1/32 = 35/32 per coordinate -> 2/n * 2 * (35/32)^2 = 2.392578125;
  // pair terms: i = j (1 + 1/8 + 1/8)^2 = 1.5625, i != j (1 + 1/8 + 1/8 - 1/4)^2 = 1, sum / n^2 = 1.28125.
  Eigen::MatrixXd two(2, 2);
  two << 0.25, 0.25, 0.75, 0.75;
  const double squared = 169.0 / 144.0 - 2.392578125 + 1.28125;
  EXPECT_NEAR(doe::centered_l2_discrepancy(two), std::sqrt(squared), 1e-15);
}

TEST(DoeMetrics, CentredL2DiscrepancyEqualsItsDefinition) {
  // Hickernell (1998): CD2^2 = sum over non-empty u of the integral over [0,1]^u of
  // (vol(J_u(x)) - #{points in J_u(x)} / n)^2, J the box between x and its nearest vertex.
  // Midpoint rule on a fine grid (the integrand is piecewise smooth, error O(h)).
  Eigen::MatrixXd x(5, 2);
  x << 0.1, 0.7, 0.35, 0.2, 0.6, 0.95, 0.8, 0.45, 0.52, 0.58;
  const int grid = 800;
  const double h = 1.0 / grid;
  auto inside = [](double xk, double yk) {  // is point coordinate yk in the box side of xk?
    return xk < 0.5 ? (yk < xk) : (yk >= xk);
  };
  auto side = [](double xk) { return xk < 0.5 ? xk : 1.0 - xk; };
  double total = 0;
  for (int k = 0; k < 2; ++k) {  // one-dimensional projections
    for (int a = 0; a < grid; ++a) {
      const double xa = (a + 0.5) * h;
      int count = 0;
      for (int i = 0; i < 5; ++i) count += inside(xa, x(i, k));
      const double local = side(xa) - count / 5.0;
      total += local * local * h;
    }
  }
  for (int a = 0; a < grid; ++a)
    for (int b = 0; b < grid; ++b) {
      const double xa = (a + 0.5) * h, xb = (b + 0.5) * h;
      int count = 0;
      for (int i = 0; i < 5; ++i) count += inside(xa, x(i, 0)) && inside(xb, x(i, 1));
      const double local = side(xa) * side(xb) - count / 5.0;
      total += local * local * h * h;
    }
  EXPECT_NEAR(doe::centered_l2_discrepancy(x), std::sqrt(total), 2e-5);  // agrees to ~1e-6
}

TEST(DoeMetrics, DistancesAndPhiP) {
  Eigen::MatrixXd x(3, 2);
  x << 0, 0, 0.3, 0.4, 1, 0;  // distances 0.5, 1, sqrt(0.49 + 0.16)
  EXPECT_NEAR(doe::min_distance(x), 0.5, 1e-15);
  const double p = 3;
  const double expected = std::pow(std::pow(0.5, -p) + 1.0 + std::pow(std::sqrt(0.65), -p), 1.0 / p);
  EXPECT_NEAR(doe::phi_p(x, p), expected, 1e-13);
  // phi_p tends to 1/min_distance as p grows (Morris & Mitchell 1995); no overflow at p = 500.
  EXPECT_NEAR(doe::phi_p(x, 500), 2.0, 1e-12);
  const auto m = doe::design_metrics(x, p);
  EXPECT_DOUBLE_EQ(m.min_distance, 0.5);
  EXPECT_DOUBLE_EQ(m.phi_p, doe::phi_p(x, p));
  Eigen::MatrixXd outside = x;
  outside(1, 1) = 1.5;
  EXPECT_THROW(doe::design_metrics(outside), std::invalid_argument);
}

// ---------------------------------------------------------------- incremental phi_p

TEST(PhiPEvaluator, IncrementalUpdateEqualsBruteForceOnLattice) {
  std::mt19937_64 rng(3);
  const int n = 25, d = 4;
  Eigen::MatrixXd levels(n, d);
  for (int k = 0; k < d; ++k) {
    std::vector<int> perm(n);
    for (int i = 0; i < n; ++i) perm[i] = i;
    std::shuffle(perm.begin(), perm.end(), rng);
    for (int i = 0; i < n; ++i) levels(i, k) = perm[i];
  }
  for (double p : {2.0, 15.0, 50.0}) {
    doe::PhiPEvaluator ev(levels, p);
    ASSERT_TRUE(ev.uses_table());
    EXPECT_NEAR(ev.phi_p(), brute_phi_p(levels, p), 1e-12 * brute_phi_p(levels, p));
    Eigen::MatrixXd x = levels;
    for (int step = 0; step < 300; ++step) {
      const int i1 = static_cast<int>(rng() % n), i2 = static_cast<int>(rng() % n), k = static_cast<int>(rng() % d);
      if (i1 == i2) continue;
      Eigen::MatrixXd y = x;
      std::swap(y(i1, k), y(i2, k));
      const double reference = brute_phi_p(y, p);
      ASSERT_NEAR(ev.phi_p_after_swap(i1, i2, k), reference, 1e-9 * reference) << "p " << p << " step " << step;
      ev.swap(i1, i2, k);
      x = y;
      ASSERT_NEAR(ev.phi_p(), reference, 1e-9 * reference);
    }
    EXPECT_TRUE((ev.points().array() == x.array()).all());
  }
}

TEST(PhiPEvaluator, IncrementalUpdateEqualsBruteForceWithFixedRows) {
  // Off the lattice (augmentation): 6 fixed points anywhere, 12 free ones.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = 18, fixed = 6, d = 3;
  Eigen::MatrixXd x(n, d);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < d; ++k) x(i, k) = u(rng);
  // p = 20: integer p/2, terms by repeated squaring; p = 15: terms by exp/log.
  for (double p : {20.0, 15.0}) {
    doe::PhiPEvaluator ev(x, p, fixed);
    ASSERT_FALSE(ev.uses_table());
    for (int step = 0; step < 200; ++step) {
      const int i1 = fixed + static_cast<int>(rng() % (n - fixed)), i2 = fixed + static_cast<int>(rng() % (n - fixed));
      const int k = static_cast<int>(rng() % d);
      if (i1 == i2) continue;
      std::swap(x(i1, k), x(i2, k));
      const double reference = brute_phi_p(x, p, fixed);
      ASSERT_NEAR(ev.phi_p_after_swap(i1, i2, k), reference, 1e-9 * reference) << "p " << p;
      ev.swap(i1, i2, k);
      ASSERT_NEAR(ev.phi_p(), reference, 1e-9 * reference) << "p " << p;
    }
    EXPECT_THROW(ev.swap(0, 7, 0), std::invalid_argument);  // row 0 is fixed
  }
}

// ---------------------------------------------------------------- Latin hypercubes

TEST(DoeSampling, LatinHypercubeStratification) {
  for (int n : {1, 2, 7, 40})
    for (int d : {1, 3, 6}) {
      doe::Options o;
      o.method = doe::Method::lhs;
      o.points = n;
      expect_latin(doe::generate(d, o), "lhs");
      expect_latin(doe::generate(d, maximin(n, 20)), "maximin-lhs");
    }
}

TEST(DoeSampling, EseImprovesOnItsRandomStart) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    doe::Summary s;
    const auto x = doe::generate(4, maximin(40, 60, seed), &s);
    // Metrics of the returned design recomputed by brute force, not taken from the summary.
    const double phi = brute_phi_p(x, 50), dmin = brute_min_distance(x);
    EXPECT_NEAR(s.metrics.phi_p, phi, 1e-9 * phi);
    EXPECT_LT(phi, 0.8 * s.start.phi_p) << seed;
    EXPECT_GT(dmin, 2.0 * s.start.min_distance) << seed;
    EXPECT_GT(s.iterations, 0);
    EXPECT_FALSE(s.time_limit_reached);
  }
  // Better than random Latin hypercubes of the same size by a wide margin.
  std::vector<double> random_dmin;
  for (std::uint64_t seed = 1; seed <= 9; ++seed) random_dmin.push_back(brute_min_distance(doe::random_lhs(40, 4, seed)));
  EXPECT_GT(brute_min_distance(doe::generate(4, maximin(40, 60))), 1.5 * median(random_dmin));
}

TEST(DoeSampling, MaximinPhaseNeverLowersTheMinimumDistance) {
  int raised = 0;
  for (std::uint64_t seed : {4u, 5u, 6u}) {
    auto with = maximin(30, 15, seed), without = with;
    without.maximin_polish = false;
    doe::Summary s;
    const double polished = brute_min_distance(doe::generate(3, with, &s));
    const double plain = brute_min_distance(doe::generate(3, without));
    // Same ESE path (same seed), then only exchanges that raise the minimum or remove a pair at it.
    EXPECT_GE(polished, plain - 1e-15) << seed;
    raised += polished > plain + 1e-12;
  }
  EXPECT_GE(raised, 1);  // with a short ESE run the phase has room to work
}

TEST(DoeSampling, SameSeedSameDesignDifferentSeedDifferent) {
  for (auto method : {doe::Method::maximin_lhs, doe::Method::lhs, doe::Method::sobol, doe::Method::halton}) {
    doe::Options o = maximin(24, 10);
    o.method = method;
    const auto a = doe::generate(3, o);
    const auto b = doe::generate(3, o);
    o.seed = 2;
    const auto c = doe::generate(3, o);
    EXPECT_TRUE((a.array() == b.array()).all()) << doe::to_string(method);
    EXPECT_GT((a - c).cwiseAbs().maxCoeff(), 1e-3) << doe::to_string(method);
  }
}

TEST(DoeSampling, TimeLimitStopsEarlyAndStillGivesALatinHypercube) {
  auto o = maximin(120, 100000);
  o.time_limit_seconds = 0.05;
  doe::Summary s;
  const auto x = doe::generate(5, o, &s);
  EXPECT_TRUE(s.time_limit_reached);
  expect_latin(x, "time-limited maximin-lhs");
  EXPECT_NE(s.report().find("time limit"), std::string::npos);
}

// ---------------------------------------------------------------- quasi-random and factorial

TEST(DoeSampling, SobolMethodIsTheScrambledSequence) {
  doe::Options o;
  o.method = doe::Method::sobol;
  o.points = 64;
  o.seed = 9;
  EXPECT_TRUE((doe::generate(7, o).array() == doe::sobol_sequence(64, 7, true, 9).array()).all());
  o.scramble = false;
  EXPECT_TRUE((doe::generate(7, o).array() == doe::sobol_sequence(64, 7, false, 0).array()).all());
}

TEST(DoeSampling, HaltonPublishedPointsAndStratification) {
  const auto x = doe::halton_sequence(4, 3, false, 0);
  // Radical inverses of 1..4 in bases 2, 3, 5.
  const double expected[4][3] = {{0.5, 1.0 / 3, 0.2}, {0.25, 2.0 / 3, 0.4}, {0.75, 1.0 / 9, 0.6}, {0.125, 4.0 / 9, 0.8}};
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(x(i, k), expected[i][k], 1e-15);
  // Random digit permutations are bijections on every digit, so the first b^m points still
  // have one point in each interval of length b^-m in the base-b coordinate.
  const auto s = doe::halton_sequence(125, 3, true, 5);
  const int bases[3] = {2, 3, 5}, counts[3] = {64, 81, 125};
  for (int k = 0; k < 3; ++k) {
    const int n = counts[k];
    std::vector<int> hits(static_cast<std::size_t>(n), 0);
    const auto sub = doe::halton_sequence(n, 3, true, 5);
    for (int i = 0; i < n; ++i) ++hits[static_cast<std::size_t>(std::floor(sub(i, k) * n))];
    for (int c = 0; c < n; ++c) ASSERT_EQ(hits[c], 1) << "base " << bases[k];
  }
  EXPECT_TRUE((s.array() >= 0).all() && (s.array() < 1).all());
}

TEST(DoeSampling, FullFactorialHasEveryCombination) {
  doe::Options o;
  o.method = doe::Method::full_factorial;
  o.levels = 3;
  const auto x = doe::generate(4, o);
  ASSERT_EQ(x.rows(), 81);
  std::set<std::vector<int>> seen;
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    std::vector<int> key;
    for (Eigen::Index k = 0; k < 4; ++k) {
      const double level = x(i, k) * 2;  // levels at 0, 1/2, 1
      ASSERT_EQ(level, std::round(level));
      key.push_back(static_cast<int>(level));
    }
    seen.insert(key);
  }
  EXPECT_EQ(seen.size(), 81u);
  // Levels derived from points = L^d; other counts are refused with the valid ones named.
  o.levels = 0;
  o.points = 32;
  EXPECT_EQ(doe::generate(5, o).rows(), 32);
  o.points = 150;
  try {
    doe::generate(5, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("243"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- augmentation

TEST(DoeAugment, KeepsTheGivenPointsBitExactly) {
  Eigen::MatrixXd existing = doe::random_lhs(15, 3, 77);
  existing(0, 0) = 0.1 + 1e-17;  // arbitrary doubles, not on any lattice
  existing(1, 1) = 1.0;
  existing(2, 2) = 0.0;
  doe::Options o = maximin(20, 30);
  doe::Summary s;
  const auto x = doe::augment(existing, o, &s);
  ASSERT_EQ(x.rows(), 35);
  for (Eigen::Index i = 0; i < 15; ++i)
    for (Eigen::Index k = 0; k < 3; ++k) {
      double a = x(i, k), b = existing(i, k);
      EXPECT_EQ(std::memcmp(&a, &b, sizeof a), 0) << i << "," << k;
    }
  expect_latin(x.bottomRows(20), "new points");
  EXPECT_EQ(s.existing_points, 15);
  EXPECT_EQ(s.new_points, 20);
}

TEST(DoeAugment, NewPointsKeepTheirDistanceFromTheExistingOnes) {
  // Reference: a random LHS fill of the same size. The optimized fill must keep its new points
  // farther from all other points than the random fills do (median of 9 seeds).
  const Eigen::MatrixXd existing = doe::generate(4, maximin(30, 30, 21));
  std::vector<double> random_fill;
  for (std::uint64_t seed = 1; seed <= 9; ++seed) {
    doe::Options o;
    o.method = doe::Method::lhs;
    o.points = 30;
    o.seed = seed;
    random_fill.push_back(min_distance_of_new(doe::augment(existing, o), 30));
  }
  const auto filled = doe::augment(existing, maximin(30, 60));
  EXPECT_GT(min_distance_of_new(filled, 30), 2.0 * median(random_fill));
  // And the new points avoid the old ones: none closer to an existing point than the smallest
  // distance a random fill reaches at its median.
  double to_existing = INFINITY;
  for (Eigen::Index i = 30; i < 60; ++i)
    for (Eigen::Index j = 0; j < 30; ++j) to_existing = std::min(to_existing, (filled.row(i) - filled.row(j)).norm());
  EXPECT_GT(to_existing, median(random_fill));
}

// ---------------------------------------------------------------- bad input

TEST(DoeSampling, BadInputGivesClearErrors) {
  try {
    doe::parse_method("maximin");
    FAIL();
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    for (const char* name : {"maximin-lhs", "lhs", "sobol", "halton", "full-factorial", "'maximin'"})
      EXPECT_NE(what.find(name), std::string::npos) << what;
  }
  for (const char* name : {"maximin-lhs", "lhs", "sobol", "halton", "full-factorial"})
    EXPECT_EQ(doe::to_string(doe::parse_method(name)), name);
  doe::Options o;
  o.points = 0;
  EXPECT_THROW(doe::generate(2, o), std::invalid_argument);
  o.points = -5;
  EXPECT_THROW(doe::generate(2, o), std::invalid_argument);
  o.points = 10;
  EXPECT_THROW(doe::generate(0, o), std::invalid_argument);
  o.phi_p_exponent = 0;
  EXPECT_THROW(doe::generate(2, o), std::invalid_argument);
  o.phi_p_exponent = 50;
  o.time_limit_seconds = 0;
  EXPECT_THROW(doe::generate(2, o), std::invalid_argument);
  o.time_limit_seconds = 5;
  Eigen::MatrixXd existing(2, 2);
  existing << 0.2, 0.3, 0.4, 1.2;
  try {
    doe::augment(existing, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("point 2"), std::string::npos) << e.what();
  }
  existing(1, 1) = 0.5;
  o.method = doe::Method::sobol;
  EXPECT_THROW(doe::augment(existing, o), std::invalid_argument);
  o.method = doe::Method::maximin_lhs;
  o.points = doe::kMaxOptimizedPoints + 1;
  EXPECT_THROW(doe::generate(2, o), std::invalid_argument);
}

TEST(DoeSampling, SummaryPrintsItself) {
  doe::Summary s;
  doe::generate(2, maximin(10, 5), &s);
  const auto json = s.to_json();
  for (const char* key : {"\"method\": \"maximin-lhs\"", "\"start\": {\"min_distance\"", "\"iterations\": 5",
                          "\"time_limit_reached\": false"})
    EXPECT_NE(json.find(key), std::string::npos) << json;
  char expected[64];
  std::snprintf(expected, sizeof expected, "\"cd2\": %.17g}", s.metrics.cd2);
  EXPECT_NE(json.find(expected), std::string::npos) << json;
  EXPECT_NE(s.report().find("ESE (p = 50): 5 iterations"), std::string::npos) << s.report();
  doe::Metrics single = doe::design_metrics(Eigen::MatrixXd::Constant(1, 2, 0.5));
  EXPECT_NE(single.to_json().find("\"min_distance\": null"), std::string::npos);  // one point: no pair
}
