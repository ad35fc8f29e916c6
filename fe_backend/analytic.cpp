#include "fe_backend/analytic.hpp"

#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace prestretch::fe_backend {
namespace {

constexpr const char* kValidNames = "valid analytic functions: ishigami, sobol-g:a=A1,A2,..., friedman";

double parse_number(std::string_view text, std::string_view context) {
  std::string s(text);
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (s.empty() || used != s.size() || !std::isfinite(v))
    throw std::invalid_argument("analytic:" + std::string(context) + ": '" + s + "' is not a number");
  return v;
}

// Gauss–Legendre nodes and weights on [0, 1] (Newton iteration on P_n, Golub–Welsch not needed
// for the small n used here).
void gauss_legendre01(int n, std::vector<double>& x, std::vector<double>& w) {
  x.assign(n, 0.0);
  w.assign(n, 0.0);
  for (int i = 0; i < n; ++i) {
    double z = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));
    double dp = 0.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1.0);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-15) break;
    }
    x[i] = 0.5 * (1.0 - z);
    w[i] = 1.0 / ((1.0 - z * z) * dp * dp);  // 2/((1-z²)P'²) scaled by 1/2 for [0,1]
  }
}

}  // namespace

AnalyticSpec parse_analytic_spec(std::string_view text) {
  AnalyticSpec spec;
  if (text == "ishigami") {
    spec.function = AnalyticFunction::ishigami;
    return spec;
  }
  if (text == "friedman") {
    spec.function = AnalyticFunction::friedman;
    return spec;
  }
  if (text.starts_with("sobol-g")) {
    spec.function = AnalyticFunction::sobol_g;
    std::string_view rest = text.substr(7);
    if (!rest.starts_with(":a="))
      throw std::invalid_argument("analytic:" + std::string(text) +
                                  ": expected sobol-g:a=A1,A2,... (one coefficient per variable)");
    rest.remove_prefix(3);
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = rest.find(',', start);
      const std::string_view item = rest.substr(start, comma == std::string_view::npos ? rest.npos : comma - start);
      const double a = parse_number(item, text);
      if (a < 0.0)
        throw std::invalid_argument("analytic:" + std::string(text) + ": coefficient " + std::string(item) +
                                    " is negative (need a_i >= 0)");
      spec.g_a.push_back(a);
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    return spec;
  }
  throw std::invalid_argument("unknown analytic function '" + std::string(text) + "'; " + kValidNames);
}

ReferenceIndices ishigami_indices(double a, double b) {
  // Closed forms (Ishigami & Homma 1990; Sobol' & Levitan 1999): with x uniform on [−π, π],
  // V1 = ½(1 + bπ⁴/5)², V2 = a²/8, V3 = 0, V13 = b²π⁸(1/18 − 1/50), V = a²/8 + bπ⁴/5 + b²π⁸/18 + ½.
  const double pi4 = std::pow(std::numbers::pi, 4), pi8 = pi4 * pi4;
  const double v1 = 0.5 * std::pow(1.0 + b * pi4 / 5.0, 2);
  const double v2 = a * a / 8.0;
  const double v13 = b * b * pi8 * (1.0 / 18.0 - 1.0 / 50.0);
  const double v = a * a / 8.0 + b * pi4 / 5.0 + b * b * pi8 / 18.0 + 0.5;
  ReferenceIndices r;
  r.variance = v;
  r.first = Eigen::Vector3d(v1 / v, v2 / v, 0.0);
  r.total = Eigen::Vector3d((v1 + v13) / v, v2 / v, v13 / v);
  return r;
}

ReferenceIndices sobol_g_indices(const std::vector<double>& a) {
  // V_i = 1 / (3 (1 + a_i)²), V = Π (1 + V_i) − 1, T_i = V_i Π_{j≠i} (1 + V_j) / V.
  const int d = static_cast<int>(a.size());
  Eigen::VectorXd vi(d);
  double prod = 1.0;
  for (int i = 0; i < d; ++i) {
    vi[i] = 1.0 / (3.0 * (1.0 + a[i]) * (1.0 + a[i]));
    prod *= 1.0 + vi[i];
  }
  ReferenceIndices r;
  r.variance = prod - 1.0;
  r.first = vi / r.variance;
  r.total.resize(d);
  for (int i = 0; i < d; ++i) r.total[i] = vi[i] * (prod / (1.0 + vi[i])) / r.variance;
  return r;
}

ReferenceIndices friedman_indices() {
  // y = g(x1, x2) + 20 (x3 − ½)² + 10 x4 + 5 x5 with g = 10 sin(π x1 x2): additive apart from g.
  // V3 = 400 Var((x − ½)²) = 400 (1/80 − 1/144), V4 = 100/12, V5 = 25/12.
  // E[g | x1] = 10 (1 − cos π x1) / (π x1); V1 = V2 = Var(E[g | x1]); V12 = Var g − V1 − V2,
  // integrated by 48-point Gauss–Legendre (smooth integrands: exact to rounding).
  std::vector<double> x, w;
  gauss_legendre01(48, x, w);
  const double pi = std::numbers::pi;
  double eg = 0.0, eg2 = 0.0, em2 = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double m = 10.0 * (1.0 - std::cos(pi * x[i])) / (pi * x[i]);
    em2 += w[i] * m * m;
    for (std::size_t j = 0; j < x.size(); ++j) {
      const double g = 10.0 * std::sin(pi * x[i] * x[j]);
      eg += w[i] * w[j] * g;
      eg2 += w[i] * w[j] * g * g;
    }
  }
  const double vg = eg2 - eg * eg;
  const double v1 = em2 - eg * eg;
  const double v12 = vg - 2.0 * v1;
  const double v3 = 400.0 * (1.0 / 80.0 - 1.0 / 144.0), v4 = 100.0 / 12.0, v5 = 25.0 / 12.0;
  const double v = vg + v3 + v4 + v5;
  ReferenceIndices r;
  r.variance = v;
  r.first.resize(5);
  r.total.resize(5);
  r.first << v1 / v, v1 / v, v3 / v, v4 / v, v5 / v;
  r.total << (v1 + v12) / v, (v1 + v12) / v, v3 / v, v4 / v, v5 / v;
  return r;
}

ReferenceIndices reference_indices(const AnalyticSpec& spec) {
  switch (spec.function) {
    case AnalyticFunction::ishigami: return ishigami_indices(spec.a, spec.b);
    case AnalyticFunction::sobol_g: return sobol_g_indices(spec.g_a);
    case AnalyticFunction::friedman: return friedman_indices();
  }
  throw std::logic_error("unreachable");
}

AnalyticBackend::AnalyticBackend(AnalyticSpec spec) : spec_(std::move(spec)) {
  if (spec_.function == AnalyticFunction::sobol_g && spec_.g_a.empty())
    throw std::invalid_argument("analytic:sobol-g needs at least one coefficient (a=A1,A2,...)");
}

std::string AnalyticBackend::name() const {
  switch (spec_.function) {
    case AnalyticFunction::ishigami: return "analytic:ishigami";
    case AnalyticFunction::friedman: return "analytic:friedman";
    case AnalyticFunction::sobol_g: {
      std::ostringstream os;
      os.precision(17);
      os << "analytic:sobol-g:a=";
      for (std::size_t i = 0; i < spec_.g_a.size(); ++i) os << (i ? "," : "") << spec_.g_a[i];
      return os.str();
    }
  }
  return "analytic";
}

int AnalyticBackend::dimensions() const {
  switch (spec_.function) {
    case AnalyticFunction::ishigami: return 3;
    case AnalyticFunction::friedman: return 5;
    case AnalyticFunction::sobol_g: return static_cast<int>(spec_.g_a.size());
  }
  return 0;
}

std::vector<doe::Variable> AnalyticBackend::variables() const {
  std::vector<doe::Variable> vars;
  const double lo = spec_.function == AnalyticFunction::ishigami ? -std::numbers::pi : 0.0;
  const double hi = spec_.function == AnalyticFunction::ishigami ? std::numbers::pi : 1.0;
  for (int i = 0; i < dimensions(); ++i) vars.push_back({"x" + std::to_string(i + 1), lo, hi});
  return vars;
}

double AnalyticBackend::value(const Eigen::VectorXd& x) const {
  const double pi = std::numbers::pi;
  switch (spec_.function) {
    case AnalyticFunction::ishigami:
      return std::sin(x[0]) + spec_.a * std::pow(std::sin(x[1]), 2) + spec_.b * std::pow(x[2], 4) * std::sin(x[0]);
    case AnalyticFunction::friedman:
      return 10.0 * std::sin(pi * x[0] * x[1]) + 20.0 * (x[2] - 0.5) * (x[2] - 0.5) + 10.0 * x[3] + 5.0 * x[4];
    case AnalyticFunction::sobol_g: {
      double g = 1.0;
      for (int i = 0; i < dimensions(); ++i) g *= (std::abs(4.0 * x[i] - 2.0) + spec_.g_a[i]) / (1.0 + spec_.g_a[i]);
      return g;
    }
  }
  return 0.0;
}

Eigen::VectorXd AnalyticBackend::gradient(const Eigen::VectorXd& x) const {
  const double pi = std::numbers::pi;
  Eigen::VectorXd g(dimensions());
  switch (spec_.function) {
    case AnalyticFunction::ishigami:
      g << std::cos(x[0]) * (1.0 + spec_.b * std::pow(x[2], 4)),
          2.0 * spec_.a * std::sin(x[1]) * std::cos(x[1]), 4.0 * spec_.b * std::pow(x[2], 3) * std::sin(x[0]);
      break;
    case AnalyticFunction::friedman: {
      const double c = 10.0 * pi * std::cos(pi * x[0] * x[1]);
      g << c * x[1], c * x[0], 40.0 * (x[2] - 0.5), 10.0, 5.0;
      break;
    }
    case AnalyticFunction::sobol_g: {
      // The G function has a kink at x_i = ½; the one-sided derivative with sign(0) = 0 is returned there.
      const int d = dimensions();
      Eigen::VectorXd factor(d);
      for (int i = 0; i < d; ++i) factor[i] = (std::abs(4.0 * x[i] - 2.0) + spec_.g_a[i]) / (1.0 + spec_.g_a[i]);
      for (int i = 0; i < d; ++i) {
        double p = 1.0;
        for (int j = 0; j < d; ++j)
          if (j != i) p *= factor[j];
        const double s = x[i] > 0.5 ? 1.0 : (x[i] < 0.5 ? -1.0 : 0.0);
        g[i] = p * 4.0 * s / (1.0 + spec_.g_a[i]);
      }
      break;
    }
  }
  return g;
}

Evaluation AnalyticBackend::evaluate(const NamedValues& point) {
  const auto t0 = std::chrono::steady_clock::now();
  Evaluation e;
  const auto vars = variables();
  Eigen::VectorXd x(vars.size());
  for (std::size_t i = 0; i < vars.size(); ++i) {
    const auto it = point.find(vars[i].name);
    if (it == point.end()) {
      e.status = Status::failed;
      e.message = name() + ": the point has no variable '" + vars[i].name + "'";
      return e;
    }
    if (!std::isfinite(it->second)) {
      e.status = Status::failed;
      e.message = name() + ": variable '" + vars[i].name + "' is not finite";
      return e;
    }
    x[static_cast<Eigen::Index>(i)] = it->second;
  }
  e.responses["y"] = value(x);
  e.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return e;
}

}  // namespace prestretch::fe_backend
