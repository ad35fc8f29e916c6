#include "doe/sampling.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "doe/phi_p.hpp"
#include "doe/sobol_sequence.hpp"

namespace prestretch::doe {

namespace {

using Clock = std::chrono::steady_clock;

// Random numbers from std::mt19937_64 through our own transforms: the standard distributions
// and std::shuffle are implementation-defined, these give the same design on every platform.
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

std::uint64_t uniform_below(std::mt19937_64& rng, std::uint64_t n) {
  // Rejection of the incomplete top block, then modulo: unbiased.
  const std::uint64_t threshold = (0 - n) % n;
  while (true) {
    const std::uint64_t r = rng();
    if (r >= threshold) return r % n;
  }
}

std::vector<int> random_permutation(int n, std::mt19937_64& rng) {
  std::vector<int> perm(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) perm[i] = i;
  for (int i = n - 1; i > 0; --i)  // Fisher-Yates
    std::swap(perm[i], perm[uniform_below(rng, static_cast<std::uint64_t>(i) + 1)]);
  return perm;
}

void check_points(int points, const char* what) {
  if (points < 1)
    throw std::invalid_argument(std::string(what) + ": number of points must be at least 1 (got " +
                                std::to_string(points) + ")");
}

void check_optimized_size(int total) {
  if (total > kMaxOptimizedPoints)
    throw std::invalid_argument("maximin-lhs optimizes at most " + std::to_string(kMaxOptimizedPoints) +
                                " points in all (got " + std::to_string(total) +
                                "); use lhs or sobol for larger designs");
}

void check_common(const Options& o) {
  if (!(o.phi_p_exponent > 0) || !std::isfinite(o.phi_p_exponent))
    throw std::invalid_argument("phi_p exponent must be a positive number (got " + std::to_string(o.phi_p_exponent) + ")");
  if (!(o.time_limit_seconds > 0))
    throw std::invalid_argument("time limit must be positive (got " + std::to_string(o.time_limit_seconds) + " s)");
  if (o.max_iterations < 0) throw std::invalid_argument("max_iterations must be >= 0");
}

// Enhanced stochastic evolutionary algorithm, Jin, Chen & Sudjianto (2005), sec. 4:
// inner loop of M iterations, each trying J random exchanges within one column (columns in
// turn) and taking the best, accepted when phi_try - phi <= T * U(0,1) (threshold acceptance);
// outer loop adapting T: improving phase (best improved in the outer iteration) cools when
// the acceptance ratio exceeds the improvement ratio; exploration phase warms quickly (T / 0.7)
// until the acceptance ratio exceeds 0.8, then cools slowly (T * 0.9) until it drops below 0.1.
struct EseResult {
  Eigen::MatrixXd best;
  int iterations = 0;
  long long tried = 0, accepted = 0;
  bool time_limit_reached = false;
};

EseResult run_ese(PhiPEvaluator& ev, int max_iterations, Clock::time_point deadline, std::mt19937_64& rng) {
  EseResult r;
  const int n = ev.rows(), d = ev.cols(), first = ev.fixed_rows();
  const int free = n - first;
  r.best = ev.points();
  if (free < 2) return r;
  const double pairs = 0.5 * free * (free - 1.0);
  const int J = static_cast<int>(std::clamp(pairs / 5.0, 1.0, 50.0));
  const int M = static_cast<int>(std::clamp(2.0 * pairs * d / J, 1.0, 100.0));
  if (max_iterations == 0) {
    // About 1e9 term updates on the lattice (table lookups), 1.5e8 off it (augmentation, where
    // each term costs a few multiplications): each tried exchange updates 2 (n - 2) terms.
    const double budget = ev.uses_table() ? 1.0e9 : 1.5e8;
    const double per_iteration = static_cast<double>(M) * J * 2.0 * std::max(n - 2, 1);
    max_iterations = static_cast<int>(std::clamp(budget / per_iteration, 30.0, 1.0e6));
  }
  double phi = ev.phi_p();
  double best_phi = phi;
  double threshold = 0.005 * phi;
  bool warming = true;
  for (int outer = 0; outer < max_iterations; ++outer) {
    const double best_before = best_phi;
    int n_accepted = 0, n_improved = 0;
    for (int inner = 0; inner < M; ++inner) {
      if (Clock::now() > deadline) {
        r.time_limit_reached = true;
        break;
      }
      const int k = inner % d;
      double best_delta = std::numeric_limits<double>::infinity();
      int b1 = -1, b2 = -1;
      for (int j = 0; j < J; ++j) {
        const int i1 = first + static_cast<int>(uniform_below(rng, static_cast<std::uint64_t>(free)));
        int i2 = first + static_cast<int>(uniform_below(rng, static_cast<std::uint64_t>(free - 1)));
        if (i2 >= i1) ++i2;
        const double delta = ev.swap_delta(i1, i2, k);
        if (delta < best_delta) best_delta = delta, b1 = i1, b2 = i2;
      }
      r.tried += J;
      if (b1 < 0) continue;
      const double phi_try = ev.cancels(best_delta) ? ev.phi_p_after_swap(b1, b2, k)
                                                    : ev.phi_from_sum(ev.sum() + best_delta);
      if (phi_try - phi <= threshold * uniform01(rng)) {
        ev.swap(b1, b2, k);
        phi = ev.phi_p();
        ++n_accepted;
        if (phi < best_phi) {
          best_phi = phi;
          r.best = ev.points();
          ++n_improved;
        }
      }
    }
    r.accepted += n_accepted;
    ++r.iterations;
    ev.refresh();  // drop the rounding drift of the incremental sum
    phi = ev.phi_p();
    if (r.time_limit_reached) break;
    const double accept_ratio = static_cast<double>(n_accepted) / M;
    const double improve_ratio = static_cast<double>(n_improved) / M;
    if (best_phi < best_before) {
      if (accept_ratio > 0.1 && improve_ratio < accept_ratio) threshold *= 0.8;
      else if (!(accept_ratio > 0.1 && improve_ratio == accept_ratio)) threshold /= 0.8;
    } else {
      // Exploration with hysteresis: warm up until more than 80 % of the moves are accepted,
      // then cool down until fewer than 10 % are, and again.
      if (warming && accept_ratio > 0.8) warming = false;
      else if (!warming && accept_ratio < 0.1) warming = true;
      threshold = warming ? threshold / 0.7 : threshold * 0.9;
    }
  }
  return r;
}

// Maximin phase: local search on the lexicographic criterion (smallest squared distance,
// number of pairs at it), Morris & Mitchell (1995) sec. 2. Only exchanges that move a row of a
// closest pair can improve it; each accepted exchange raises the minimum or removes a pair at
// the minimum. Stops at a local optimum (no such exchange in any column) or at the deadline.
long long maximin_polish(PhiPEvaluator& ev, Clock::time_point deadline, bool* time_out) {
  const int n = ev.rows(), d = ev.cols(), first = ev.fixed_rows();
  if (n - first < 2) return 0;
  // Squared distances are recomputed from the coordinates so no tolerance is needed on the
  // lattice; off the lattice (augment) ties within 1e-12 relative count as equal.
  auto tie = [](double a, double b) {
    return std::isfinite(a) && std::isfinite(b) && std::abs(a - b) <= 1e-12 * std::max(a, b);
  };
  Eigen::MatrixXd x = ev.points();
  Eigen::MatrixXd D(n, n);
  auto dist2 = [&](int i, int j) { return (x.row(i) - x.row(j)).squaredNorm(); };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) D(i, j) = i == j ? std::numeric_limits<double>::infinity() : dist2(i, j);
  auto counted = [&](int i, int j) { return i != j && (i >= first || j >= first); };
  auto state = [&](double& dmin, long long& count) {
    dmin = std::numeric_limits<double>::infinity();
    count = 0;
    for (int i = 0; i < n; ++i)
      for (int j = std::max(i + 1, first); j < n; ++j) {
        if (tie(D(i, j), dmin)) ++count;
        else if (D(i, j) < dmin) dmin = D(i, j), count = 1;
      }
  };
  double dmin;
  long long count;
  state(dmin, count);
  long long accepted = 0;
  std::vector<double> new1(static_cast<std::size_t>(n)), new2(static_cast<std::size_t>(n));
  bool improved = true;
  while (improved) {
    improved = false;
    // Rows touching a closest pair, in index order (deterministic).
    std::vector<int> critical;
    for (int i = first; i < n; ++i)
      for (int j = 0; j < n; ++j)
        if (counted(i, j) && tie(D(i, j), dmin)) {
          critical.push_back(i);
          break;
        }
    for (int i1 : critical) {
      for (int k = 0; k < d && !improved; ++k) {
        for (int i2 = first; i2 < n && !improved; ++i2) {
          if (i2 == i1 || x(i1, k) == x(i2, k)) continue;
          if (Clock::now() > deadline) {
            *time_out = true;
            ev = PhiPEvaluator(x, ev.exponent(), first);
            return accepted;
          }
          const double a = x(i1, k), b = x(i2, k);
          long long removed = 0, added = 0;
          bool worse = false;
          for (int j = 0; j < n && !worse; ++j) {
            if (j == i1 || j == i2) continue;
            const double dj = (b - x(j, k)) * (b - x(j, k)) - (a - x(j, k)) * (a - x(j, k));
            new1[j] = D(i1, j) + dj;
            new2[j] = D(i2, j) - dj;
            for (double v : {new1[j], new2[j]}) {
              if (tie(v, dmin)) ++added;
              else if (v < dmin) worse = true;
            }
            if (tie(D(i1, j), dmin)) ++removed;
            if (tie(D(i2, j), dmin)) ++removed;
          }
          if (worse || count - removed + added >= count) continue;
          for (int j = 0; j < n; ++j) {
            if (j == i1 || j == i2) continue;
            D(i1, j) = D(j, i1) = new1[j];
            D(i2, j) = D(j, i2) = new2[j];
          }
          std::swap(x(i1, k), x(i2, k));
          ++accepted;
          improved = true;
          state(dmin, count);
        }
      }
      if (improved) break;
    }
  }
  ev = PhiPEvaluator(x, ev.exponent(), first);
  return accepted;
}

Eigen::MatrixXd centred_lhs_levels(int points, int dimensions, std::mt19937_64& rng) {
  Eigen::MatrixXd levels(points, dimensions);
  for (int k = 0; k < dimensions; ++k) {
    const auto perm = random_permutation(points, rng);
    for (int i = 0; i < points; ++i) levels(i, k) = perm[i];
  }
  return levels;
}

std::vector<int> first_primes(int count) {
  std::vector<int> primes;
  for (int c = 2; static_cast<int>(primes.size()) < count; ++c) {
    bool prime = true;
    for (int p : primes) {
      if (p * p > c) break;
      if (c % p == 0) {
        prime = false;
        break;
      }
    }
    if (prime) primes.push_back(c);
  }
  return primes;
}

void fill_summary(Summary* s, const Options& o, int dimensions, int existing, const Eigen::MatrixXd& start,
                  const Eigen::MatrixXd& design, Clock::time_point t0) {
  if (!s) return;
  s->method = o.method;
  s->dimensions = dimensions;
  s->existing_points = existing;
  s->new_points = static_cast<int>(design.rows()) - existing;
  s->phi_p_exponent = o.phi_p_exponent;
  s->start = design_metrics(start, o.phi_p_exponent);
  s->metrics = design_metrics(design, o.phi_p_exponent);
  s->seconds = std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

Method parse_method(std::string_view name) {
  if (name == "maximin-lhs") return Method::maximin_lhs;
  if (name == "lhs") return Method::lhs;
  if (name == "sobol") return Method::sobol;
  if (name == "halton") return Method::halton;
  if (name == "full-factorial") return Method::full_factorial;
  throw std::invalid_argument("unknown DOE method '" + std::string(name) +
                              "' (valid: maximin-lhs, lhs, sobol, halton, full-factorial)");
}

std::string to_string(Method method) {
  switch (method) {
    case Method::maximin_lhs: return "maximin-lhs";
    case Method::lhs: return "lhs";
    case Method::sobol: return "sobol";
    case Method::halton: return "halton";
    case Method::full_factorial: return "full-factorial";
  }
  return "?";
}

std::string Summary::report() const {
  std::ostringstream out;
  out.precision(6);
  out << "DOE " << to_string(method) << ": " << new_points << " new points";
  if (existing_points) out << " + " << existing_points << " existing";
  out << " in " << dimensions << " dimensions, " << seconds << " s\n";
  if (method == Method::maximin_lhs) {
    out << "  start (random LHS): " << start.report() << "\n";
    out << "  ESE (p = " << phi_p_exponent << "): " << iterations << " iterations, " << exchanges_tried
        << " exchanges tried, " << exchanges_accepted << " accepted; maximin phase: " << polish_exchanges
        << " exchanges\n";
    if (time_limit_reached) out << "  stopped by the time limit: the design depends on machine speed\n";
  }
  out << "  design (unit cube): " << metrics.report() << "\n";
  return out.str();
}

std::string Summary::to_json() const {
  std::ostringstream out;
  out.precision(17);
  out << "{\"method\": \"" << to_string(method) << "\", \"dimensions\": " << dimensions
      << ", \"existing_points\": " << existing_points << ", \"new_points\": " << new_points
      << ", \"phi_p_exponent\": " << phi_p_exponent << ", \"start\": " << start.to_json()
      << ", \"metrics\": " << metrics.to_json() << ", \"iterations\": " << iterations
      << ", \"exchanges_tried\": " << exchanges_tried << ", \"exchanges_accepted\": " << exchanges_accepted
      << ", \"polish_exchanges\": " << polish_exchanges << ", \"seconds\": " << seconds
      << ", \"time_limit_reached\": " << (time_limit_reached ? "true" : "false") << "}";
  return out.str();
}

Eigen::MatrixXd random_lhs(int points, int dimensions, std::uint64_t seed) {
  check_points(points, "lhs");
  if (dimensions < 1) throw std::invalid_argument("lhs: dimensions must be at least 1");
  std::mt19937_64 rng(seed);
  Eigen::MatrixXd x(points, dimensions);
  for (int k = 0; k < dimensions; ++k) {
    const auto perm = random_permutation(points, rng);
    for (int i = 0; i < points; ++i) x(i, k) = (perm[i] + uniform01(rng)) / points;
  }
  return x;
}

Eigen::MatrixXd halton_sequence(int points, int dimensions, bool scramble, std::uint64_t seed) {
  check_points(points, "halton");
  if (dimensions < 1) throw std::invalid_argument("halton: dimensions must be at least 1");
  const auto primes = first_primes(dimensions);
  std::mt19937_64 rng(seed);
  Eigen::MatrixXd x(points, dimensions);
  for (int k = 0; k < dimensions; ++k) {
    const int b = primes[k];
    // Enough digits to resolve 2^-53, so scrambled trailing digits fill the interval too.
    const int digits = static_cast<int>(std::ceil(53.0 / std::log2(static_cast<double>(b)))) + 1;
    // Random digit permutations (Matousek 1998 / Owen's random digit scrambling without the
    // nesting): an independent random permutation of {0..b-1} for every digit position.
    std::vector<std::vector<int>> perm;
    if (scramble)
      for (int q = 0; q < digits; ++q) perm.push_back(random_permutation(b, rng));
    for (int i = 0; i < points; ++i) {
      // Unscrambled: indices 1..n (index 0 is the origin); scrambled: 0..n-1.
      std::uint64_t index = static_cast<std::uint64_t>(i) + (scramble ? 0 : 1);
      double value = 0, scale = 1.0 / b;
      for (int q = 0; q < digits && (scramble || index > 0); ++q) {
        const int digit = static_cast<int>(index % b);
        index /= b;
        value += (scramble ? perm[q][digit] : digit) * scale;
        scale /= b;
      }
      x(i, k) = std::min(value, std::nextafter(1.0, 0.0));
    }
  }
  return x;
}

Eigen::MatrixXd full_factorial(int levels, int dimensions) {
  if (levels < 1) throw std::invalid_argument("full-factorial: levels must be at least 1");
  if (dimensions < 1) throw std::invalid_argument("full-factorial: dimensions must be at least 1");
  const double rows = std::pow(static_cast<double>(levels), dimensions);
  if (rows > 1e7) throw std::invalid_argument("full-factorial: " + std::to_string(levels) + "^" +
                                              std::to_string(dimensions) + " points is too many");
  const auto n = static_cast<Eigen::Index>(std::llround(rows));
  Eigen::MatrixXd x(n, dimensions);
  for (Eigen::Index i = 0; i < n; ++i) {
    Eigen::Index rest = i;
    for (int k = dimensions - 1; k >= 0; --k) {
      const auto level = rest % levels;
      rest /= levels;
      x(i, k) = levels == 1 ? 0.5 : static_cast<double>(level) / (levels - 1);
    }
  }
  return x;
}

Eigen::MatrixXd generate(int dimensions, const Options& o, Summary* summary) {
  const auto t0 = Clock::now();
  if (dimensions < 1) throw std::invalid_argument("DOE: at least one design variable is needed");
  check_common(o);
  if (o.method != Method::full_factorial || o.levels == 0) check_points(o.points, to_string(o.method).c_str());
  Eigen::MatrixXd design, start;
  switch (o.method) {
    case Method::lhs: design = random_lhs(o.points, dimensions, o.seed); break;
    case Method::sobol: design = sobol_sequence(o.points, dimensions, o.scramble, o.seed); break;
    case Method::halton: design = halton_sequence(o.points, dimensions, o.scramble, o.seed); break;
    case Method::full_factorial: {
      int levels = o.levels;
      if (levels == 0) {
        levels = static_cast<int>(std::llround(std::pow(static_cast<double>(o.points), 1.0 / dimensions)));
        if (std::pow(static_cast<double>(levels), dimensions) != static_cast<double>(o.points)) {
          std::string hint;
          for (int l = 2; l <= 5; ++l) hint += (hint.empty() ? "" : ", ") + std::to_string(static_cast<long long>(std::pow(l, dimensions)));
          throw std::invalid_argument("full-factorial with " + std::to_string(dimensions) + " variables needs points = L^" +
                                      std::to_string(dimensions) + " (" + hint + ", ...) or explicit levels; got " +
                                      std::to_string(o.points));
        }
      } else if (o.levels < 1) {
        throw std::invalid_argument("full-factorial: levels must be at least 1");
      }
      design = full_factorial(levels, dimensions);
      break;
    }
    case Method::maximin_lhs: {
      check_optimized_size(o.points);
      std::mt19937_64 rng(o.seed);
      const int n = o.points;
      PhiPEvaluator ev(centred_lhs_levels(n, dimensions, rng), o.phi_p_exponent);
      // Levels l = 0..n-1 sit at stratum centres (l + 1/2) / n.
      auto to_unit_cube = [n](const Eigen::MatrixXd& levels) { return ((levels.array() + 0.5) / n).matrix(); };
      start = to_unit_cube(ev.points());
      const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.time_limit_seconds));
      auto ese = run_ese(ev, o.max_iterations, deadline, rng);
      long long polished = 0;
      bool time_out = ese.time_limit_reached;
      if (o.maximin_polish && !time_out) {
        PhiPEvaluator best(ese.best, o.phi_p_exponent);
        polished = maximin_polish(best, deadline, &time_out);
        ese.best = best.points();
      }
      design = to_unit_cube(ese.best);
      if (summary) {
        summary->iterations = ese.iterations;
        summary->exchanges_tried = ese.tried;
        summary->exchanges_accepted = ese.accepted;
        summary->polish_exchanges = polished;
        summary->time_limit_reached = time_out;
      }
      break;
    }
  }
  if (start.size() == 0) start = design;
  fill_summary(summary, o, dimensions, 0, start, design, t0);
  return design;
}

Eigen::MatrixXd augment(const Eigen::MatrixXd& existing, const Options& o, Summary* summary) {
  const auto t0 = Clock::now();
  check_common(o);
  check_points(o.points, "augment");
  const int d = static_cast<int>(existing.cols());
  const int n0 = static_cast<int>(existing.rows());
  if (d < 1) throw std::invalid_argument("augment: the existing design has no columns");
  if (o.method != Method::maximin_lhs && o.method != Method::lhs)
    throw std::invalid_argument("augment: method " + to_string(o.method) + " cannot augment a design (use maximin-lhs or lhs)");
  for (int i = 0; i < n0; ++i)
    for (int k = 0; k < d; ++k)
      if (!(existing(i, k) >= 0.0 && existing(i, k) <= 1.0))
        throw std::invalid_argument("augment: existing point " + std::to_string(i + 1) + ", coordinate " +
                                    std::to_string(k + 1) + " = " + std::to_string(existing(i, k)) +
                                    " lies outside the bounds");
  const int m = o.points;
  Eigen::MatrixXd design(n0 + m, d);
  design.topRows(n0) = existing;
  if (o.method == Method::lhs) {
    design.bottomRows(m) = random_lhs(m, d, o.seed);
    fill_summary(summary, o, d, n0, design, design, t0);
    return design;
  }
  check_optimized_size(n0 + m);
  std::mt19937_64 rng(o.seed);
  // New points on the centres of an m-stratum Latin hypercube; ESE exchanges keep that.
  design.bottomRows(m) = ((centred_lhs_levels(m, d, rng).array() + 0.5) / m).matrix();
  const Eigen::MatrixXd start = design;
  PhiPEvaluator ev(design, o.phi_p_exponent, n0);
  const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.time_limit_seconds));
  auto ese = run_ese(ev, o.max_iterations, deadline, rng);
  long long polished = 0;
  bool time_out = ese.time_limit_reached;
  if (o.maximin_polish && !time_out) {
    PhiPEvaluator best(ese.best, o.phi_p_exponent, n0);
    polished = maximin_polish(best, deadline, &time_out);
    ese.best = best.points();
  }
  design.bottomRows(m) = ese.best.bottomRows(m);
  design.topRows(n0) = existing;  // bit-exact, whatever happened in between
  if (summary) {
    summary->iterations = ese.iterations;
    summary->exchanges_tried = ese.tried;
    summary->exchanges_accepted = ese.accepted;
    summary->polish_exchanges = polished;
    summary->time_limit_reached = time_out;
  }
  fill_summary(summary, o, d, n0, start, design, t0);
  return design;
}

}  // namespace prestretch::doe
