#include "doe/phi_p.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace prestretch::doe {

namespace {
constexpr double kMaxTableSize = 4.0e6;  // squared lattice distances up to this use the table
}

PhiPEvaluator::PhiPEvaluator(const Eigen::MatrixXd& points, double p, int fixed_rows)
    : n_(static_cast<int>(points.rows())), d_(static_cast<int>(points.cols())), fixed_(fixed_rows), p_(p) {
  if (!(p > 0) || !std::isfinite(p)) throw std::invalid_argument("phi_p exponent must be positive and finite");
  if (fixed_rows < 0 || fixed_rows > n_) throw std::invalid_argument("PhiPEvaluator: bad number of fixed rows");
  x_.resize(static_cast<std::size_t>(n_) * d_);
  bool lattice = true;
  for (int k = 0; k < d_; ++k)
    for (int i = 0; i < n_; ++i) {
      const double v = points(i, k);
      x_[static_cast<std::size_t>(k) * n_ + i] = v;
      lattice = lattice && v == std::round(v);
    }
  d2_.assign(static_cast<std::size_t>(n_) * n_, 0.0);
  double min_d2 = std::numeric_limits<double>::infinity(), max_d2 = 0;
  for (int i = 0; i < n_; ++i)
    for (int j = i + 1; j < n_; ++j) {
      double s = 0;
      for (int k = 0; k < d_; ++k) {
        const double diff = coordinate(i, k) - coordinate(j, k);
        s += diff * diff;
      }
      d2(i, j) = d2(j, i) = s;
      if (j >= fixed_) min_d2 = std::min(min_d2, s);
      max_d2 = std::max(max_d2, s);
    }
  // Reference so that the largest term (closest pair) stays near 1 and no term overflows:
  // (d2/ref)^(-p/2) <= e^600 as long as d2 >= ref e^(-1200/p).
  const double positive_min = min_d2 > 0 && std::isfinite(min_d2) ? min_d2 : 1.0;
  log_ref_ = std::log(positive_min);
  // After any exchange a squared distance stays below d (range of the levels)^2.
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (double v : x_) lo = std::min(lo, v), hi = std::max(hi, v);
  const double bound = n_ > 0 ? std::max(max_d2, d_ * (hi - lo) * (hi - lo)) : 0.0;
  if (lattice && bound <= kMaxTableSize) {
    // Lattice: squared distances are integers >= 1 (or 0 for coincident points), precompute
    // every term once; cap the reference so that the term at d2 = 1 stays below e^600.
    log_ref_ = std::min(log_ref_, 1200.0 / p_);
    table_.resize(static_cast<std::size_t>(bound) + 1);
    table_[0] = std::numeric_limits<double>::infinity();
    for (std::size_t s = 1; s < table_.size(); ++s)
      table_[s] = std::exp(-0.5 * p_ * (std::log(static_cast<double>(s)) - log_ref_));
  }
  ref_ = std::exp(log_ref_);
  if (0.5 * p_ == std::round(0.5 * p_) && p_ <= 256) half_power_ = static_cast<int>(0.5 * p_);
  t_.assign(static_cast<std::size_t>(n_) * n_, 0.0);
  for (int i = 0; i < n_; ++i)
    for (int j = 0; j < n_; ++j)
      if (i != j && (i >= fixed_ || j >= fixed_)) t(i, j) = term(d2(i, j));
  refresh();
}

double PhiPEvaluator::term(double s) const {
  if (!table_.empty()) return table_[static_cast<std::size_t>(s)];
  if (s <= 0) return std::numeric_limits<double>::infinity();
  if (half_power_ > 0) {
    // (ref / d2)^(p/2) for integer p/2 by repeated squaring: a few multiplications instead of
    // exp and log (the off-lattice path of augment()).
    double base = ref_ / s, result = 1.0;
    for (int e = half_power_; e > 0; e >>= 1) {
      if (e & 1) result *= base;
      base *= base;
    }
    return result;
  }
  return std::exp(-0.5 * p_ * (std::log(s) - log_ref_));
}

double PhiPEvaluator::phi_from_sum(double sum) const {
  // sum = sum (d2/ref)^(-p/2) = ref^(p/2) sum d^-p, so phi_p = sum^(1/p) / sqrt(ref).
  if (!(sum > 0)) return 0.0;
  return std::exp(std::log(sum) / p_ - 0.5 * log_ref_);
}

void PhiPEvaluator::refresh() {
  double s = 0;
  for (int i = 0; i < n_; ++i)
    for (int j = std::max(i + 1, fixed_); j < n_; ++j) s += t(i, j);
  sum_ = s;
  peak_ = s;
}

double PhiPEvaluator::swap_delta(int i1, int i2, int k) const {
  const double* col = &x_[static_cast<std::size_t>(k) * n_];
  const double a = col[i1], b = col[i2];
  if (a == b || i1 == i2) return 0.0;
  // (b - x_j)^2 - (a - x_j)^2 = (b - a)(a + b - 2 x_j): row i1 gains it, row i2 loses it.
  const double diff = b - a, sum_ab = a + b;
  const double* d1 = &d2_[static_cast<std::size_t>(i1) * n_];
  const double* d2r = &d2_[static_cast<std::size_t>(i2) * n_];
  const double* t1 = &t_[static_cast<std::size_t>(i1) * n_];
  const double* t2 = &t_[static_cast<std::size_t>(i2) * n_];
  double delta = 0;
  if (!table_.empty()) {
    const double* tab = table_.data();
    for (int j = 0; j < n_; ++j) {
      if (j == i1 || j == i2) continue;
      const double dj = diff * (sum_ab - 2.0 * col[j]);
      delta += tab[static_cast<std::size_t>(d1[j] + dj)] - t1[j] + tab[static_cast<std::size_t>(d2r[j] - dj)] - t2[j];
    }
  } else {
    for (int j = 0; j < n_; ++j) {
      if (j == i1 || j == i2) continue;
      const double dj = diff * (sum_ab - 2.0 * col[j]);
      delta += term(d1[j] + dj) - t1[j] + term(d2r[j] - dj) - t2[j];
    }
  }
  return delta;
}

double PhiPEvaluator::phi_p_after_swap(int i1, int i2, int k) const {
  const double delta = swap_delta(i1, i2, k);
  if (!cancels(delta)) return phi_from_sum(sum_ + delta);
  PhiPEvaluator copy = *this;
  copy.swap(i1, i2, k);
  copy.refresh();
  return copy.phi_p();
}

void PhiPEvaluator::swap(int i1, int i2, int k) {
  if (i1 < fixed_ || i2 < fixed_) throw std::invalid_argument("PhiPEvaluator::swap: row is fixed");
  double* col = &x_[static_cast<std::size_t>(k) * n_];
  const double a = col[i1], b = col[i2];
  if (a == b || i1 == i2) return;
  const double diff = b - a, sum_ab = a + b;
  double delta = 0;
  for (int j = 0; j < n_; ++j) {
    if (j == i1 || j == i2) continue;
    const double dj = diff * (sum_ab - 2.0 * col[j]);
    const double n1 = d2(i1, j) + dj, n2 = d2(i2, j) - dj;
    const double u1 = term(n1), u2 = term(n2);
    delta += u1 - t(i1, j) + u2 - t(i2, j);
    d2(i1, j) = d2(j, i1) = n1;
    d2(i2, j) = d2(j, i2) = n2;
    t(i1, j) = t(j, i1) = u1;
    t(i2, j) = t(j, i2) = u2;
  }
  std::swap(col[i1], col[i2]);
  sum_ += delta;
  // Adding then removing a large term (a close pair) leaves a rounding error of about
  // eps * (largest sum since the last refresh): recompute when that could exceed ~1e-10 relative.
  peak_ = std::max(peak_, sum_);
  if (sum_ < 1e-6 * peak_) refresh();
}

Eigen::MatrixXd PhiPEvaluator::points() const {
  Eigen::MatrixXd out(n_, d_);
  for (int k = 0; k < d_; ++k)
    for (int i = 0; i < n_; ++i) out(i, k) = coordinate(i, k);
  return out;
}

double PhiPEvaluator::min_squared_distance() const {
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n_; ++i)
    for (int j = std::max(i + 1, fixed_); j < n_; ++j) best = std::min(best, d2(i, j));
  return best;
}

}  // namespace prestretch::doe
