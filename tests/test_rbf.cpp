// Tests of the Hardy multiquadric RBF against independent references: exact linear reproduction,
// brute-force leave-one-out refits, central finite differences, bit-exact JSON round trips.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numeric>
#include <random>

#include "surrogate/rbf.hpp"

using namespace prestretch;
using surrogate::AccuracyReport;
using surrogate::fit_rbf;
using surrogate::RbfModel;
using surrogate::RbfOptions;
using surrogate::Smoothing;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// Plain Latin hypercube in physical units (one stratum per point and variable), seeded.
MatrixXd lhs(int n, const std::vector<doe::Variable>& vars, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  MatrixXd X(n, static_cast<Eigen::Index>(vars.size()));
  std::vector<int> perm(static_cast<std::size_t>(n));
  for (std::size_t j = 0; j < vars.size(); ++j) {
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), rng);
    for (int i = 0; i < n; ++i)
      X(i, static_cast<Eigen::Index>(j)) =
          vars[j].lower + (vars[j].upper - vars[j].lower) * (perm[static_cast<std::size_t>(i)] + u(rng)) / n;
  }
  return X;
}

MatrixXd uniform(int n, const std::vector<doe::Variable>& vars, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  MatrixXd X(n, static_cast<Eigen::Index>(vars.size()));
  for (std::size_t j = 0; j < vars.size(); ++j) {
    std::uniform_real_distribution<double> u(vars[j].lower, vars[j].upper);
    for (int i = 0; i < n; ++i) X(i, static_cast<Eigen::Index>(j)) = u(rng);
  }
  return X;
}

template <class F>
VectorXd apply(const MatrixXd& X, F f) {
  VectorXd y(X.rows());
  for (Eigen::Index i = 0; i < X.rows(); ++i) y[i] = f(VectorXd(X.row(i).transpose()));
  return y;
}

const std::vector<doe::Variable> kVars3{{"a", -1.0, 3.0}, {"b", 0.05, 0.45}, {"c", 10.0, 20.0}};

double smooth3(const VectorXd& x) {
  return std::sin(1.3 * x[0]) + 4.0 * std::exp(-10.0 * (x[1] - 0.2) * (x[1] - 0.2)) + 0.02 * x[2] * x[0];
}

double rms(const VectorXd& a, const VectorXd& b) { return std::sqrt((a - b).squaredNorm() / a.size()); }

}  // namespace

TEST(Rbf, ReproducesLinearFunctionsForAnyShape) {
  const auto X = lhs(30, kVars3, 1);
  auto linear = [](const VectorXd& x) { return 3.0 + 2.0 * x[0] - 7.5 * x[1] + 0.25 * x[2]; };
  const VectorXd y = apply(X, linear);
  const auto Xt = uniform(200, kVars3, 2);
  const VectorXd yt = apply(Xt, linear);
  for (double c : {0.02, 0.3, 3.0}) {
    RbfOptions o;
    o.shape = c;
    const RbfModel m = fit_rbf(X, y, kVars3, "y", o);
    EXPECT_LT((m.predict(Xt) - yt).cwiseAbs().maxCoeff(), 1e-9) << "shape " << c;
    // The gradient of a linear function is its coefficient vector everywhere.
    const VectorXd g = m.gradient(Xt.row(7).transpose());
    EXPECT_NEAR(g[0], 2.0, 1e-8);
    EXPECT_NEAR(g[1], -7.5, 1e-8);
    EXPECT_NEAR(g[2], 0.25, 1e-8);
  }
  // Also with the shape tuned (the LOO error of a linear function is ~0 for every c).
  const RbfModel m = fit_rbf(X, y, kVars3, "y");
  EXPECT_LT((m.predict(Xt) - yt).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(Rbf, InterpolatesTheData) {
  const auto X = lhs(60, kVars3, 3);
  const VectorXd y = apply(X, smooth3);
  for (bool aniso : {false, true}) {
    RbfOptions o;
    o.anisotropic = aniso;
    AccuracyReport rep;
    const RbfModel m = fit_rbf(X, y, kVars3, "y", o, &rep);
    const double range = y.maxCoeff() - y.minCoeff();
    EXPECT_LT((m.predict(X) - y).cwiseAbs().maxCoeff(), 1e-10 * range);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(m.predict(VectorXd(X.row(i).transpose())), y[i], 1e-10 * range);
    EXPECT_GT(rep.r2, 1.0 - 1e-12);
    EXPECT_LT(rep.rms_rel, 1e-10);
    EXPECT_EQ(rep.n_points, 60);
    EXPECT_GT(rep.shape, 0.0);
  }
}

TEST(Rbf, RippaLooEqualsBruteForceRefits) {
  const auto X = lhs(40, kVars3, 4);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.05);
  VectorXd y = apply(X, smooth3);
  for (auto& v : y) v += noise(rng);
  struct Case { bool aniso; Smoothing smoothing; };
  for (const Case cs : {Case{false, Smoothing::off}, Case{true, Smoothing::off}, Case{true, Smoothing::automatic}}) {
    RbfOptions o;
    o.anisotropic = cs.aniso;
    o.smoothing = cs.smoothing;
    AccuracyReport rep;
    const RbfModel full = fit_rbf(X, y, kVars3, "y", o, &rep);
    if (cs.smoothing == Smoothing::automatic) EXPECT_GT(rep.ridge, 0.0);
    // Refit without point k at the same c, s, lambda and predict it.
    RbfOptions fixed;
    fixed.shape = full.shape();
    fixed.scales.assign(full.scales().data(), full.scales().data() + full.scales().size());
    fixed.smoothing = Smoothing::fixed;
    fixed.ridge = full.ridge();
    double press = 0.0;
    for (Eigen::Index k = 0; k < X.rows(); ++k) {
      MatrixXd Xk(X.rows() - 1, X.cols());
      VectorXd yk(X.rows() - 1);
      for (Eigen::Index i = 0, r = 0; i < X.rows(); ++i)
        if (i != k) { Xk.row(r) = X.row(i); yk[r++] = y[i]; }
      const RbfModel mk = fit_rbf(Xk, yk, kVars3, "y", fixed);
      const double brute = mk.predict(VectorXd(X.row(k).transpose()));
      EXPECT_NEAR(rep.loo_predicted[k], brute, 1e-8 * (1.0 + std::abs(brute))) << "point " << k;
      press += (y[k] - brute) * (y[k] - brute);
    }
    EXPECT_NEAR(rep.loo_rms, std::sqrt(press / X.rows()), 1e-8);
  }
}

TEST(Rbf, GradientEqualsCentralDifferences) {
  const auto X = lhs(50, kVars3, 6);
  const VectorXd y = apply(X, smooth3);
  RbfOptions o;
  o.anisotropic = true;
  const RbfModel m = fit_rbf(X, y, kVars3, "y", o);
  const auto Xt = uniform(20, kVars3, 7);
  for (Eigen::Index i = 0; i < Xt.rows(); ++i) {
    const VectorXd x = Xt.row(i).transpose();
    const VectorXd g = m.gradient(x);
    for (int j = 0; j < 3; ++j) {
      const double h = 1e-5 * (kVars3[j].upper - kVars3[j].lower);
      VectorXd xp = x, xm = x;
      xp[j] += h;
      xm[j] -= h;
      const double fd = (m.predict(xp) - m.predict(xm)) / (2.0 * h);
      EXPECT_NEAR(g[j], fd, 1e-6 * (1.0 + std::abs(fd))) << "point " << i << " variable " << j;
    }
  }
}

TEST(Rbf, JsonRoundTripPredictsBitIdentically) {
  const auto X = lhs(35, kVars3, 8);
  const VectorXd y = apply(X, smooth3);
  RbfOptions o;
  o.anisotropic = true;
  const RbfModel m = fit_rbf(X, y, kVars3, "force", o);
  const auto path = std::filesystem::temp_directory_path() / "prestretch_test_rbf_model.json";
  m.save(path);
  const RbfModel back = RbfModel::load(path);
  EXPECT_EQ(back.response(), "force");
  ASSERT_EQ(back.variables().size(), 3u);
  EXPECT_EQ(back.variables()[1].name, "b");
  EXPECT_EQ(back.variables()[1].lower, 0.05);
  const auto Xt = uniform(100, kVars3, 9);
  const VectorXd p0 = m.predict(Xt), p1 = back.predict(Xt);
  for (Eigen::Index i = 0; i < Xt.rows(); ++i) {
    EXPECT_EQ(p0[i], p1[i]);
    const VectorXd x = Xt.row(i).transpose();
    EXPECT_EQ(m.predict(x), back.predict(x));
    EXPECT_EQ(m.gradient(x), back.gradient(x));
    // Batch and single-point evaluation sum in the same order: the same bits.
    EXPECT_EQ(m.predict(x), p0[i]);
  }
  std::filesystem::remove(path);
}

TEST(Rbf, LoadErrorsNameFileAndKey) {
  const auto X = lhs(10, kVars3, 10);
  const RbfModel m = fit_rbf(X, apply(X, smooth3), kVars3, "y");
  const auto path = std::filesystem::temp_directory_path() / "prestretch_test_rbf_bad.json";
  auto expect = [&](const std::string& text, const std::string& fragment) {
    std::ofstream(path) << text;
    try {
      RbfModel::load(path);
      FAIL() << "no error for " << fragment;
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(path.string()), std::string::npos) << what;
      EXPECT_NE(what.find(fragment), std::string::npos) << what;
    }
  };
  auto j = m.to_json();
  j.erase("weights");
  expect(j.dump(), "'weights'");
  j = m.to_json();
  j["variables"][1].erase("upper");
  expect(j.dump(), "variables[1].upper");
  j = m.to_json();
  j["shape"] = "wide";
  expect(j.dump(), "'shape'");
  j = m.to_json();
  j["weights"].erase(0);
  expect(j.dump(), "inconsistent sizes");
  expect("{\"format\": ", "not valid JSON");
  std::filesystem::remove(path);
  EXPECT_THROW(RbfModel::load(path), std::runtime_error);
}

TEST(Rbf, ErrorFallsAsPointsAreAdded) {
  const std::vector<doe::Variable> vars{{"x1", 0.0, 1.0}, {"x2", 0.0, 1.0}};
  auto f = [](const VectorXd& x) { return std::exp(x[0]) * std::sin(3.0 * x[1]) + x[0] * x[0]; };
  const auto Xt = uniform(2000, vars, 11);
  const VectorXd yt = apply(Xt, f);
  double previous = std::numeric_limits<double>::infinity(), first = 0.0;
  for (int n : {10, 20, 40, 80, 160}) {
    const auto X = lhs(n, vars, 12 + static_cast<std::uint64_t>(n));
    const RbfModel m = fit_rbf(X, apply(X, f), vars, "y");
    const double e = rms(m.predict(Xt), yt);
    if (n == 10) first = e;
    EXPECT_LT(e, previous) << n << " points";
    previous = e;
  }
  EXPECT_LT(previous, 1e-2 * first);  // far faster than the O(h^2) of piecewise-linear interpolation
}

TEST(Rbf, SmoothingBeatsInterpolationOnNoisyData) {
  const std::vector<doe::Variable> vars{{"x1", 0.0, 1.0}, {"x2", 0.0, 1.0}};
  auto f = [](const VectorXd& x) { return std::sin(4.0 * x[0]) + std::cos(3.0 * x[1]); };
  const auto X = lhs(80, vars, 20);
  const VectorXd truth = apply(X, f);
  std::mt19937_64 rng(21);
  std::normal_distribution<double> noise(0.0, 0.1);
  VectorXd y = truth;
  for (auto& v : y) v += noise(rng);
  const auto Xt = uniform(2000, vars, 22);
  const VectorXd yt = apply(Xt, f);
  const double e_interp = rms(fit_rbf(X, y, vars, "y").predict(Xt), yt);
  for (auto criterion : {surrogate::Criterion::loo, surrogate::Criterion::gcv}) {
    RbfOptions o;
    o.smoothing = Smoothing::automatic;
    o.criterion = criterion;
    AccuracyReport rep;
    const double e_smooth = rms(fit_rbf(X, y, vars, "y", o, &rep).predict(Xt), yt);
    EXPECT_LT(e_smooth, 0.8 * e_interp) << rep.criterion;
    // The training residual of a smoothed fit is about the noise level, not zero.
    EXPECT_GT(rep.rms, 0.03);
    EXPECT_LT(rep.rms, 0.2);
  }
}

TEST(Rbf, AnisotropicScalesFollowTheActiveVariable) {
  // y depends on a alone: LOO tuning must stretch a (large scale) relative to b and c.
  const auto X = lhs(40, kVars3, 30);
  const VectorXd y = apply(X, [](const VectorXd& x) { return std::sin(2.0 * x[0]); });
  RbfOptions o;
  o.anisotropic = true;
  AccuracyReport iso_rep, aniso_rep;
  fit_rbf(X, y, kVars3, "y", {}, &iso_rep);
  fit_rbf(X, y, kVars3, "y", o, &aniso_rep);
  ASSERT_EQ(aniso_rep.scales.size(), 3u);
  EXPECT_GT(aniso_rep.scales[0], 3.0 * aniso_rep.scales[1]);
  EXPECT_GT(aniso_rep.scales[0], 3.0 * aniso_rep.scales[2]);
  EXPECT_LE(aniso_rep.criterion_value, iso_rep.criterion_value);
}

TEST(Rbf, BadInputGivesClearErrors) {
  auto X = lhs(12, kVars3, 40);
  VectorXd y = apply(X, smooth3);
  auto message = [&](const MatrixXd& Xb, const VectorXd& yb) {
    try {
      fit_rbf(Xb, yb, kVars3, "y");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  MatrixXd Xd = X;
  Xd.row(4) = Xd.row(1);
  EXPECT_NE(message(Xd, y).find("points 2 and 5"), std::string::npos) << message(Xd, y);
  EXPECT_NE(message(X.topRows(4), y.head(4)).find("too few"), std::string::npos);
  EXPECT_EQ(message(X.topRows(5), y.head(5)), "no error");  // d + 2 is enough
  MatrixXd Xn = X;
  Xn(3, 1) = std::nan("");
  EXPECT_NE(message(Xn, y).find("point 4, variable 'b'"), std::string::npos) << message(Xn, y);
  VectorXd yn = y;
  yn[6] = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(X, yn).find("point 7, response 'y'"), std::string::npos);
  MatrixXd Xc = X;
  Xc.col(2).setConstant(12.0);
  EXPECT_NE(message(Xc, y).find("variable 'c'"), std::string::npos) << message(Xc, y);
  EXPECT_NE(message(X, y.head(11)).find("values of response"), std::string::npos);
  RbfOptions bad;
  bad.shape = -1.0;
  EXPECT_THROW(fit_rbf(X, y, kVars3, "y", bad), std::invalid_argument);
}

TEST(Rbf, ConstantResponseFitsTheConstantWithAWarning) {
  const auto X = lhs(12, kVars3, 50);
  AccuracyReport rep;
  const RbfModel m = fit_rbf(X, VectorXd::Constant(12, 4.25), kVars3, "y", {}, &rep);
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_NE(rep.warnings[0].find("constant"), std::string::npos);
  const auto Xt = uniform(10, kVars3, 51);
  EXPECT_EQ(m.predict(Xt), VectorXd::Constant(10, 4.25));
  EXPECT_EQ(m.gradient(Xt.row(0).transpose()), VectorXd::Zero(3));
  EXPECT_TRUE(std::isfinite(rep.r2));
}

TEST(Rbf, IllConditioningIsReported) {
  const std::vector<doe::Variable> vars{{"x1", 0.0, 1.0}, {"x2", 0.0, 1.0}};
  const auto X = lhs(40, vars, 60);
  const VectorXd y = apply(X, [](const VectorXd& x) { return std::sin(3.0 * x[0]) * x[1]; });
  RbfOptions o;
  o.shape = 0.05;  // small c: well conditioned
  AccuracyReport good, flat;
  fit_rbf(X, y, vars, "y", o, &good);
  EXPECT_TRUE(good.warnings.empty());
  EXPECT_LT(good.condition_estimate, 1e12);
  o.shape = 2.0;  // near the flat limit the reduced matrix is close to singular
  fit_rbf(X, y, vars, "y", o, &flat);
  EXPECT_GT(flat.condition_estimate, 1e12);
  std::string all;
  for (const auto& w : flat.warnings) all += w + "\n";
  EXPECT_NE(all.find("ill-conditioned"), std::string::npos) << all;
  EXPECT_NE(all.find("rounding errors"), std::string::npos) << all;
  // Further out the Cholesky factorisation fails: a clear error, not NaN weights.
  o.shape = 6.0;
  try {
    fit_rbf(X, y, vars, "y", o);
    FAIL() << "no error at shape 6";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("numerically singular"), std::string::npos) << e.what();
  }
  const auto j = flat.to_json();
  for (const char* key : {"r2", "rms", "rms_rel", "loo_rms", "loo_r2", "max_abs_error", "n_points", "shape",
                          "scales", "ridge", "condition_estimate", "warnings", "points"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["points"]["loo_predicted"].size(), 40u);
  EXPECT_NE(flat.report().find("leave-one-out"), std::string::npos);
}

TEST(Rbf, GcvEqualsItsHatMatrixDefinition) {
  // The smoothed fit is linear in y: column k of the hat matrix H is the fit to the unit vector e_k.
  // GCV = n |(I - H) y|^2 / tr(I - H)^2 (Craven & Wahba 1979), compared in normalised units.
  const auto X = lhs(30, kVars3, 70);
  std::mt19937_64 rng(71);
  std::normal_distribution<double> noise(0.0, 0.1);
  VectorXd y = apply(X, smooth3);
  for (auto& v : y) v += noise(rng);
  RbfOptions fixed;
  fixed.shape = 0.4;
  fixed.smoothing = Smoothing::fixed;
  fixed.ridge = 0.05;
  fixed.criterion = surrogate::Criterion::gcv;
  AccuracyReport rep;
  fit_rbf(X, y, kVars3, "y", fixed, &rep);
  EXPECT_GT(rep.rms, 0.01);  // a real smoothing, not an interpolation
  const Eigen::Index n = X.rows();
  MatrixXd H(n, n);
  for (Eigen::Index k = 0; k < n; ++k)
    H.col(k) = fit_rbf(X, VectorXd::Unit(n, k), kVars3, "e", fixed).predict(X);
  const VectorXd r = y - H * y;
  const double trace = static_cast<double>(n) - H.trace();
  const double gcv = static_cast<double>(n) * r.squaredNorm() / (trace * trace);
  const double variance = (y.array() - y.mean()).square().sum() / static_cast<double>(n - 1);
  EXPECT_NEAR(rep.criterion_value * variance, gcv, 1e-8 * gcv);
  EXPECT_NEAR((H * y - rep.fitted).cwiseAbs().maxCoeff(), 0.0, 1e-9);
}
