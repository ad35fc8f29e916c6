#include "doe/metrics.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace prestretch::doe {

std::string Metrics::report() const {
  std::ostringstream out;
  out.precision(6);
  out << "min_distance " << min_distance << "  phi_p " << phi_p << "  cd2 " << cd2;
  return out.str();
}

namespace {
std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
}  // namespace

std::string Metrics::to_json() const {
  return "{\"min_distance\": " + json_number(min_distance) + ", \"phi_p\": " + json_number(phi_p) +
         ", \"cd2\": " + json_number(cd2) + "}";
}

double min_distance(const Eigen::MatrixXd& x) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = i + 1; j < x.rows(); ++j) best = std::min(best, (x.row(i) - x.row(j)).squaredNorm());
  return std::sqrt(best);
}

double phi_p(const Eigen::MatrixXd& x, double p) {
  if (!(p > 0)) throw std::invalid_argument("phi_p: exponent p must be positive");
  // phi_p = d_min^-1 (sum (d_min/d_ij)^p)^(1/p): scaled so that no term overflows even for
  // large p or nearly coincident points.
  const double dmin = min_distance(x);
  if (x.rows() < 2) return 0.0;
  if (dmin == 0.0) return std::numeric_limits<double>::infinity();
  double sum = 0.0;
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = i + 1; j < x.rows(); ++j)
      sum += std::pow(dmin / (x.row(i) - x.row(j)).norm(), p);
  return std::pow(sum, 1.0 / p) / dmin;
}

double centered_l2_discrepancy(const Eigen::MatrixXd& x) {
  // Hickernell (1998), Math. Comp. 67, 299-322, eq. (5.1b):
  // CD2^2 = (13/12)^d - 2/n sum_i prod_k (1 + |z_ik|/2 - z_ik^2/2)
  //         + 1/n^2 sum_{i,j} prod_k (1 + |z_ik|/2 + |z_jk|/2 - |x_ik - x_jk|/2),  z = x - 1/2.
  const auto n = static_cast<double>(x.rows());
  const auto d = x.cols();
  if (x.rows() == 0) throw std::invalid_argument("centred L2 discrepancy of an empty design");
  double single = 0.0, pairs = 0.0;
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    double prod = 1.0;
    for (Eigen::Index k = 0; k < d; ++k) {
      const double z = std::abs(x(i, k) - 0.5);
      prod *= 1.0 + 0.5 * z - 0.5 * z * z;
    }
    single += prod;
    for (Eigen::Index j = 0; j < x.rows(); ++j) {
      double q = 1.0;
      for (Eigen::Index k = 0; k < d; ++k)
        q *= 1.0 + 0.5 * std::abs(x(i, k) - 0.5) + 0.5 * std::abs(x(j, k) - 0.5) - 0.5 * std::abs(x(i, k) - x(j, k));
      pairs += q;
    }
  }
  const double squared = std::pow(13.0 / 12.0, static_cast<double>(d)) - 2.0 / n * single + pairs / (n * n);
  return std::sqrt(std::max(squared, 0.0));
}

Metrics design_metrics(const Eigen::MatrixXd& unit, double p) {
  for (Eigen::Index i = 0; i < unit.rows(); ++i)
    for (Eigen::Index k = 0; k < unit.cols(); ++k)
      if (!(unit(i, k) >= 0.0 && unit(i, k) <= 1.0))
        throw std::invalid_argument("design_metrics: point " + std::to_string(i + 1) + " coordinate " +
                                    std::to_string(k + 1) + " = " + std::to_string(unit(i, k)) +
                                    " is outside the unit cube");
  Metrics m;
  m.min_distance = min_distance(unit);
  m.phi_p = phi_p(unit, p);
  m.cd2 = centered_l2_discrepancy(unit);
  return m;
}

}  // namespace prestretch::doe
