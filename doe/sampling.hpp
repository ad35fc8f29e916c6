#pragma once
// Space-filling designs of experiments in the unit cube [0,1]^d (n x d, one point per row):
// optimized (maximin) Latin hypercubes, random Latin hypercubes, scrambled Sobol', Halton and
// full factorial designs, and augmentation of an existing design with fixed points.
// Map to physical units with to_physical() (doe/design.hpp).
#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <string_view>

#include "doe/metrics.hpp"

namespace prestretch::doe {

// Largest design maximin-lhs / augment() optimize (memory and time grow as n^2).
inline constexpr int kMaxOptimizedPoints = 5000;

enum class Method { maximin_lhs, lhs, sobol, halton, full_factorial };

// "maximin-lhs", "lhs", "sobol", "halton", "full-factorial"; anything else throws
// std::invalid_argument listing the valid names.
Method parse_method(std::string_view name);
std::string to_string(Method method);

struct Options {
  Method method = Method::maximin_lhs;
  // Number of points (new points for augment()). Full factorial: see `levels`.
  int points = 0;
  std::uint64_t seed = 1;
  // Exponent p of the Morris-Mitchell criterion optimized by maximin-lhs and augment().
  double phi_p_exponent = 50;
  // Wall-clock cap of the maximin-lhs / augment optimization. The design is deterministic for a
  // seed as long as the iteration budget ends first (Summary::time_limit_reached tells).
  double time_limit_seconds = 5;
  // Outer iterations of the enhanced stochastic evolutionary algorithm; 0 = automatic budget of
  // about 1e9 distance-term updates for generate() (150 x 5: 675 iterations, about 1.2 s on one
  // core) and 1.5e8 for augment() (150 + 50 in 5-D: 75 iterations, about 1.5 s), at least 30.
  int max_iterations = 0;
  // Final maximin phase after ESE: exchanges accepted only when they raise the smallest distance
  // (or keep it and reduce the number of pairs at that distance).
  bool maximin_polish = true;
  // Full factorial: levels per dimension, at 0, 1/(L-1), ..., 1 (corners included). 0 = derive
  // from points, which must then be L^d.
  int levels = 0;
  // Sobol' and Halton: randomize (Sobol': linear matrix scramble + digital shift; Halton: random
  // digit permutations). Unscrambled Sobol' starts at the origin; unscrambled Halton at index 1.
  bool scramble = true;
};

struct Summary {
  Method method = Method::maximin_lhs;
  int dimensions = 0;
  int existing_points = 0;  // fixed rows (augment)
  int new_points = 0;
  Metrics start;            // of the starting design (maximin-lhs: the random LHS ESE starts from)
  Metrics metrics;          // of the returned design, all rows
  double phi_p_exponent = 50;
  int iterations = 0;       // ESE outer iterations
  long long exchanges_tried = 0;
  long long exchanges_accepted = 0;
  long long polish_exchanges = 0;  // accepted in the maximin phase
  double seconds = 0;
  bool time_limit_reached = false;

  std::string report() const;
  // One JSON object: method, counts, start and final metrics, iterations, seconds, ...
  std::string to_json() const;
};

// n x d design in the unit cube. Throws std::invalid_argument for dimensions < 1, points < 1,
// a non-positive exponent or time limit, a full factorial whose points are not L^d.
// Summary metrics cost O(n^2 d): they are computed only when a Summary is requested.
// maximin-lhs keeps two n x n matrices: it accepts at most kMaxOptimizedPoints points.
Eigen::MatrixXd generate(int dimensions, const Options& options, Summary* summary = nullptr);

// The rows of existing_unit unchanged (bit for bit), followed by options.points new rows that
// fill the space around them: a Latin hypercube of the new points (one per 1/points stratum in
// every column) whose phi_p over all pairs involving a new point is minimized by ESE with the
// existing points fixed (LS-OPT's staged space filling), then the maximin phase.
// options.method must be maximin_lhs (optimized) or lhs (the new points are a random LHS).
// Throws std::invalid_argument when an existing coordinate is outside [0,1] (naming its row).
Eigen::MatrixXd augment(const Eigen::MatrixXd& existing_unit, const Options& options, Summary* summary = nullptr);

// Latin hypercube helpers, exposed for tests and for other libraries.
// Random LHS: column k is (permutation + U(0,1)) / n (McKay, Beckman & Conover 1979).
Eigen::MatrixXd random_lhs(int points, int dimensions, std::uint64_t seed);
// Halton sequence with the first d primes as bases (Halton 1960).
Eigen::MatrixXd halton_sequence(int points, int dimensions, bool scramble, std::uint64_t seed);
// Every combination of `levels` levels in each dimension, levels^d rows, last column fastest.
Eigen::MatrixXd full_factorial(int levels, int dimensions);

}  // namespace prestretch::doe
