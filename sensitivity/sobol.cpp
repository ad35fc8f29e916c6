#include "sensitivity/sobol.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

#include "doe/sobol_sequence.hpp"

namespace prestretch::sensitivity {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Weighted mean <g> = Σ w_j g_j / Σ w_j; the bootstrap draws integer weights (resample counts),
// which is the same as recomputing on the resampled rows.
struct Weighted {
  const Eigen::VectorXd& w;
  double total;
  double mean(const Eigen::ArrayXd& g) const { return (w.array() * g).sum() / total; }
};

// Janon et al. 2014 estimator of the closed index of the coordinates shared by y and y'.
double janon(const Weighted& W, const Eigen::ArrayXd& y, const Eigen::ArrayXd& yp) {
  const double m = W.mean(0.5 * (y + yp));
  const double num = W.mean(y * yp) - m * m;
  const double den = W.mean(0.5 * (y.square() + yp.square())) - m * m;
  return den > 0.0 ? num / den : kNaN;
}

SobolEstimates estimate(const Eigen::VectorXd& w, const Eigen::VectorXd& fA, const Eigen::VectorXd& fB,
                        const Eigen::MatrixXd& fAB, FirstOrderEstimator first, TotalEstimator total) {
  const Weighted W{w, w.sum()};
  const Eigen::Index d = fAB.cols();
  SobolEstimates e;
  const Eigen::ArrayXd a = fA.array(), b = fB.array();
  e.mean = 0.5 * (W.mean(a) + W.mean(b));
  e.variance = 0.5 * (W.mean(a.square()) + W.mean(b.square())) - e.mean * e.mean;
  const double V = e.variance > 0.0 ? e.variance : kNaN;
  e.first.resize(d);
  e.total.resize(d);
  for (Eigen::Index i = 0; i < d; ++i) {
    const Eigen::ArrayXd ab = fAB.col(i).array();
    e.first[i] = first == FirstOrderEstimator::janon ? janon(W, b, ab) : W.mean(b * (ab - a)) / V;
    e.total[i] = total == TotalEstimator::jansen ? 0.5 * W.mean((a - ab).square()) / V : 1.0 - janon(W, a, ab);
  }
  return e;
}

double percentile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

Eigen::VectorXd shares(const Eigen::VectorXd& s) {
  const double sum = s.sum();
  if (!(sum > 0.0)) return Eigen::VectorXd::Constant(s.size(), kNaN);
  return s / sum;
}

nlohmann::json vec(const Eigen::VectorXd& v) {
  auto j = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) j.push_back(std::isfinite(v[i]) ? nlohmann::json(v[i]) : nlohmann::json());
  return j;
}

nlohmann::json mat(const Eigen::MatrixXd& m) {
  auto j = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) j.push_back(vec(m.row(i).transpose()));
  return j;
}

const char* name_of(FirstOrderEstimator e) { return e == FirstOrderEstimator::janon ? "janon2014" : "saltelli2010"; }
const char* name_of(TotalEstimator e) { return e == TotalEstimator::jansen ? "jansen1999" : "janon2014"; }

}  // namespace

SobolEstimates sobol_estimates(const Eigen::VectorXd& fA, const Eigen::VectorXd& fB, const Eigen::MatrixXd& fAB,
                               FirstOrderEstimator first, TotalEstimator total) {
  if (fA.size() != fB.size() || fAB.rows() != fA.size())
    throw std::invalid_argument("sobol_estimates: f(A), f(B) and f(A_B) must have the same number of rows");
  return estimate(Eigen::VectorXd::Ones(fA.size()), fA, fB, fAB, first, total);
}

SobolIndices sobol_indices(const std::function<Eigen::VectorXd(const Eigen::MatrixXd&)>& f,
                           const std::vector<std::string>& names, const SobolOptions& o) {
  const int d = static_cast<int>(names.size());
  if (d == 0) throw std::invalid_argument("sobol: no variables");
  if (2 * d > doe::sobol_max_dimensions())
    throw std::invalid_argument("sobol: " + std::to_string(d) + " variables; at most " +
                                std::to_string(doe::sobol_max_dimensions() / 2) + " (the sample has dimension 2d)");
  if (!(o.confidence > 0.0 && o.confidence < 1.0))
    throw std::invalid_argument("sobol: confidence must lie in (0, 1), got " + std::to_string(o.confidence));
  if (o.bootstrap < 0) throw std::invalid_argument("sobol: bootstrap must be >= 0");
  const int per_row = o.second_order ? 2 * d + 2 : d + 2;
  const long long raw = o.evaluations / per_row;
  if (raw < 2)
    throw std::invalid_argument("sobol: evaluations = " + std::to_string(o.evaluations) + " is too small for " +
                                std::to_string(d) + " variables: need at least " + std::to_string(2 * per_row) +
                                " (N_b (" + (o.second_order ? "2d + 2" : "d + 2") + ") with N_b >= 2)");
  int nb = 1;
  while (2LL * nb <= raw && nb < (1 << 30) / per_row) nb *= 2;

  const Eigen::MatrixXd AB = doe::sobol_sequence(nb, 2 * d, true, o.seed);
  const Eigen::MatrixXd A = AB.leftCols(d), B = AB.rightCols(d);
  const int blocks = per_row;
  Eigen::MatrixXd X(static_cast<Eigen::Index>(nb) * blocks, d);
  X.topRows(nb) = A;
  X.middleRows(nb, nb) = B;
  for (int i = 0; i < d; ++i) {
    Eigen::MatrixXd Ai = A;
    Ai.col(i) = B.col(i);
    X.middleRows(static_cast<Eigen::Index>(nb) * (2 + i), nb) = Ai;
  }
  if (o.second_order)
    for (int i = 0; i < d; ++i) {
      Eigen::MatrixXd Bi = B;
      Bi.col(i) = A.col(i);
      X.middleRows(static_cast<Eigen::Index>(nb) * (2 + d + i), nb) = Bi;
    }
  const Eigen::VectorXd y = f(X);
  if (y.size() != X.rows())
    throw std::runtime_error("sobol: the function returned " + std::to_string(y.size()) + " values for " +
                             std::to_string(X.rows()) + " points");
  for (Eigen::Index k = 0; k < y.size(); ++k)
    if (!std::isfinite(y[k])) {
      std::ostringstream os;
      os.precision(10);
      os << "sobol: non-finite output at sample point " << k << " (unit coordinates";
      for (int j = 0; j < d; ++j) os << (j ? ", " : " ") << X(k, j);
      os << ")";
      throw std::runtime_error(os.str());
    }
  const Eigen::VectorXd fA = y.head(nb), fB = y.segment(nb, nb);
  Eigen::MatrixXd fAB(nb, d), fBA;
  for (int i = 0; i < d; ++i) fAB.col(i) = y.segment(static_cast<Eigen::Index>(nb) * (2 + i), nb);
  if (o.second_order) {
    fBA.resize(nb, d);
    for (int i = 0; i < d; ++i) fBA.col(i) = y.segment(static_cast<Eigen::Index>(nb) * (2 + d + i), nb);
  }

  SobolIndices r;
  r.names = names;
  r.evaluations = static_cast<int>(X.rows());
  r.base_samples = nb;
  r.bootstrap = o.bootstrap;
  r.confidence = o.confidence;
  r.first_estimator = name_of(o.first_estimator);
  r.total_estimator = name_of(o.total_estimator);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(nb);
  const SobolEstimates e = estimate(ones, fA, fB, fAB, o.first_estimator, o.total_estimator);
  r.first = e.first;
  r.total = e.total;
  r.mean = e.mean;
  r.variance = e.variance;
  if (!(e.variance > 0.0))
    r.warnings.push_back("the output is constant over the sample (variance 0): the indices are undefined (NaN)");
  r.shares_first = shares(r.first);
  r.shares_total = shares(r.total);

  r.second = Eigen::MatrixXd::Constant(d, d, kNaN);
  if (o.second_order) {
    const Weighted W{ones, static_cast<double>(nb)};
    for (int i = 0; i < d; ++i)
      for (int j = i + 1; j < d; ++j) {
        const double closed = janon(W, fBA.col(i).array(), fAB.col(j).array());
        r.second(i, j) = r.second(j, i) = closed - r.first[i] - r.first[j];
      }
  }

  r.first_ci = Eigen::MatrixXd::Constant(d, 2, kNaN);
  r.total_ci = Eigen::MatrixXd::Constant(d, 2, kNaN);
  if (o.bootstrap > 0) {
    std::mt19937_64 rng(o.seed + 1);
    std::uniform_int_distribution<int> pick(0, nb - 1);
    std::vector<std::vector<double>> bs_first(d), bs_total(d);
    Eigen::VectorXd w(nb);
    for (int rep = 0; rep < o.bootstrap; ++rep) {
      w.setZero();
      for (int k = 0; k < nb; ++k) w[pick(rng)] += 1.0;
      const SobolEstimates b = estimate(w, fA, fB, fAB, o.first_estimator, o.total_estimator);
      for (int i = 0; i < d; ++i) {
        bs_first[i].push_back(b.first[i]);
        bs_total[i].push_back(b.total[i]);
      }
    }
    const double lo = 0.5 * (1.0 - o.confidence), hi = 0.5 * (1.0 + o.confidence);
    for (int i = 0; i < d; ++i) {
      r.first_ci(i, 0) = percentile(bs_first[i], lo);
      r.first_ci(i, 1) = percentile(bs_first[i], hi);
      r.total_ci(i, 0) = percentile(bs_total[i], lo);
      r.total_ci(i, 1) = percentile(bs_total[i], hi);
    }
  }
  return r;
}

nlohmann::json SobolIndices::to_json() const {
  nlohmann::json j;
  j["names"] = names;
  j["first"] = vec(first);
  j["total"] = vec(total);
  j["first_ci"] = mat(first_ci);
  j["total_ci"] = mat(total_ci);
  j["shares_first"] = vec(shares_first);
  j["shares_total"] = vec(shares_total);
  j["evaluations"] = evaluations;
  j["base_samples"] = base_samples;
  j["bootstrap"] = bootstrap;
  j["confidence"] = confidence;
  j["mean"] = mean;
  j["variance"] = variance;
  j["estimators"] = {{"first", first_estimator}, {"total", total_estimator}};
  j["warnings"] = warnings;
  {  // only when computed
    bool any = false;
    for (Eigen::Index i = 0; i < second.rows(); ++i)
      for (Eigen::Index k = 0; k < second.cols(); ++k) any = any || std::isfinite(second(i, k));
    if (any) j["second"] = mat(second);
  }
  return j;
}

std::string SobolIndices::report() const {
  std::ostringstream os;
  char line[256];
  std::snprintf(line, sizeof line, "Sobol indices: %d evaluations (N_b = %d), estimators %s / %s, variance %.6g\n",
                evaluations, base_samples, first_estimator.c_str(), total_estimator.c_str(), variance);
  os << line;
  const bool ci = bootstrap > 0;
  std::snprintf(line, sizeof line, "  %-16s %9s %s %9s %s %8s %8s\n", "variable", "first", ci ? "       CI          " : "",
                "total", ci ? "       CI          " : "", "share S", "share T");
  os << line;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    char cf[64] = "", ct[64] = "";
    if (ci) {
      std::snprintf(cf, sizeof cf, "[%7.4f, %7.4f]", first_ci(k, 0), first_ci(k, 1));
      std::snprintf(ct, sizeof ct, "[%7.4f, %7.4f]", total_ci(k, 0), total_ci(k, 1));
    }
    std::snprintf(line, sizeof line, "  %-16s %9.4f %s %9.4f %s %7.1f%% %7.1f%%\n", names[i].c_str(), first[k], cf,
                  total[k], ct, 100.0 * shares_first[k], 100.0 * shares_total[k]);
    os << line;
  }
  if (ci) {
    std::snprintf(line, sizeof line, "  (%.0f%% percentile bootstrap intervals, %d resamples)\n", 100 * confidence,
                  bootstrap);
    os << line;
  }
  for (const auto& w : warnings) os << "  warning: " << w << "\n";
  return os.str();
}

}  // namespace prestretch::sensitivity
