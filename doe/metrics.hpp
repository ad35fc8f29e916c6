#pragma once
// Space-filling quality of a design in the unit cube [0,1]^d (one point per row).
#include <Eigen/Dense>
#include <string>

namespace prestretch::doe {

struct Metrics {
  // Smallest Euclidean distance between two points (maximin criterion, Johnson et al. 1990).
  double min_distance = 0.0;
  // Morris & Mitchell (1995) criterion phi_p = (sum_{i<j} d_ij^-p)^(1/p); smaller is better,
  // tends to 1/min_distance as p grows.
  double phi_p = 0.0;
  // Hickernell's (1998) centred L2 discrepancy CD2 (the square root of his closed form
  // eq. 5.1b; scipy.stats.qmc.discrepancy(method="CD") returns its square). Smaller is better.
  double cd2 = 0.0;

  std::string report() const;   // "min_distance 0.41  phi_p 2.6  cd2 0.03"
  std::string to_json() const;  // {"min_distance": .., "phi_p": .., "cd2": ..}; non-finite -> null
};

// Needs at least two points for min_distance and phi_p (one point gives +inf and 0).
// Cost O(n^2 d). Throws std::invalid_argument when a coordinate lies outside [0,1].
Metrics design_metrics(const Eigen::MatrixXd& unit, double p = 50);

// The parts on their own.
double min_distance(const Eigen::MatrixXd& points);
double phi_p(const Eigen::MatrixXd& points, double p);
double centered_l2_discrepancy(const Eigen::MatrixXd& unit);

}  // namespace prestretch::doe
