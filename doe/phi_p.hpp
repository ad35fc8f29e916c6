#pragma once
// Incremental Morris-Mitchell phi_p for column exchanges, the inner operation of the enhanced
// stochastic evolutionary algorithm (Jin, Chen & Sudjianto 2005, J. Stat. Plan. Inference 134,
// 268-287, sec. 4.2.1): exchanging two entries of column k changes only the distances of the two
// rows to the others, so the new phi_p costs O(n) instead of O(n^2 d).
#include <Eigen/Dense>
#include <vector>

namespace prestretch::doe {

class PhiPEvaluator {
 public:
  // points: n x d. Rows [0, fixed_rows) are fixed (augmentation); pairs of two fixed rows do not
  // enter the sum (they are constant). When every coordinate is an integer (lattice levels) and the
  // largest squared distance is small, d^-p is read from a precomputed table.
  PhiPEvaluator(const Eigen::MatrixXd& points, double p, int fixed_rows = 0);

  int rows() const { return n_; }
  int cols() const { return d_; }
  int fixed_rows() const { return fixed_; }
  double exponent() const { return p_; }
  bool uses_table() const { return !table_.empty(); }

  // phi_p = (sum over counted pairs of d_ij^-p)^(1/p), in the units of the points.
  double phi_p() const { return phi_from_sum(sum_); }
  // phi_p after exchanging entries (i1, k) and (i2, k), nothing is changed. O(n).
  // When the exchange removes the dominant term (the sum falls by more than 1e6) the new sum
  // is recomputed from scratch, O(n^2), to avoid the cancellation.
  double phi_p_after_swap(int i1, int i2, int k) const;
  // Change of the (normalized) sum; phi_from_sum(sum() + delta) is the new phi_p.
  double swap_delta(int i1, int i2, int k) const;
  double sum() const { return sum_; }
  double phi_from_sum(double sum) const;
  // True when sum() + delta has lost its relative precision (see phi_p_after_swap).
  bool cancels(double delta) const { return sum_ + delta < 1e-6 * sum_; }

  // Performs the exchange and updates distances and the sum. O(n).
  void swap(int i1, int i2, int k);
  // Recomputes the sum from the stored distances (removes drift of the incremental updates).
  void refresh();

  double coordinate(int i, int k) const { return x_[static_cast<std::size_t>(k) * n_ + i]; }
  Eigen::MatrixXd points() const;
  // Smallest squared distance over counted pairs.
  double min_squared_distance() const;

 private:
  double term(double d2) const;
  double& d2(int i, int j) { return d2_[static_cast<std::size_t>(i) * n_ + j]; }
  double d2(int i, int j) const { return d2_[static_cast<std::size_t>(i) * n_ + j]; }
  double& t(int i, int j) { return t_[static_cast<std::size_t>(i) * n_ + j]; }
  double t(int i, int j) const { return t_[static_cast<std::size_t>(i) * n_ + j]; }

  int n_ = 0, d_ = 0, fixed_ = 0;
  double p_ = 50;
  double log_ref_ = 0;         // terms are (d2 / ref)^(-p/2), ref chosen so nothing overflows
  double ref_ = 1;
  int half_power_ = 0;         // p / 2 when it is an integer (fast power), else 0
  std::vector<double> x_;      // column-major n x d
  std::vector<double> d2_;     // n x n squared distances
  std::vector<double> t_;      // n x n terms (d2 / ref)^(-p/2), 0 for fixed-fixed pairs
  std::vector<double> table_;  // term by integer squared distance, when on a lattice
  double sum_ = 0;
  double peak_ = 0;            // largest sum since the last refresh (bounds the drift)
};

}  // namespace prestretch::doe
