#include "optimizer/slsqp.hpp"

#include <nlopt.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include "doe/sobol_sequence.hpp"

namespace prestretch::optimizer {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double parse_double(const std::string& s, std::string_view whole, const char* what) {
  std::size_t used = 0;
  double v = kNaN;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (s.empty() || used != s.size() || !std::isfinite(v))
    throw std::invalid_argument("'" + std::string(whole) + "': " + what + " '" + s + "' is not a finite number");
  return v;
}

std::string trim(std::string_view t) {
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.front()))) t.remove_prefix(1);
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.remove_suffix(1);
  return std::string(t);
}

const char* result_name(nlopt_result r) {
  switch (r) {
    case NLOPT_SUCCESS: return "success";
    case NLOPT_STOPVAL_REACHED: return "stopval reached";
    case NLOPT_FTOL_REACHED: return "ftol reached";
    case NLOPT_XTOL_REACHED: return "xtol reached";
    case NLOPT_MAXEVAL_REACHED: return "maxeval reached";
    case NLOPT_MAXTIME_REACHED: return "maxtime reached";
    case NLOPT_FAILURE: return "failure";
    case NLOPT_INVALID_ARGS: return "invalid arguments";
    case NLOPT_OUT_OF_MEMORY: return "out of memory";
    case NLOPT_ROUNDOFF_LIMITED: return "roundoff limited";
    case NLOPT_FORCED_STOP: return "forced stop";
    default: return "unknown";
  }
}

// The model seen in unit-cube coordinates, with a one-point cache (SLSQP asks for the objective and
// every constraint at the same point) and an evaluation counter.
struct Scaled {
  Scaled(const Problem& p, const std::vector<Target>& t, const std::vector<Constraint>& c)
      : problem(p), targets(t), constraints(c) {}
  const Problem& problem;
  Eigen::VectorXd lower, width;
  std::vector<int> target_index, constraint_index;
  const std::vector<Target>& targets;
  const std::vector<Constraint>& constraints;
  long long evaluations = 0;
  Eigen::VectorXd cached_u;
  bool cached_jac = false;
  Eigen::VectorXd values;
  Eigen::MatrixXd jac_u;  // responses x d, d r / d u
  std::string error;

  Eigen::VectorXd to_x(const Eigen::VectorXd& u) const { return lower + (u.array() * width.array()).matrix(); }

  void eval(const Eigen::VectorXd& u, bool need_jac) {
    if (cached_u.size() == u.size() && cached_u == u && (cached_jac || !need_jac)) return;
    const Eigen::VectorXd x = to_x(u);
    values.resize(static_cast<Eigen::Index>(problem.responses.size()));
    Eigen::MatrixXd jac;
    problem.evaluate(x, values, need_jac ? &jac : nullptr);
    ++evaluations;
    if (values.size() != static_cast<Eigen::Index>(problem.responses.size()))
      throw std::runtime_error("optimize: the model returned " + std::to_string(values.size()) + " responses, expected " +
                               std::to_string(problem.responses.size()));
    if (need_jac) {
      if (jac.rows() != values.size() || jac.cols() != u.size())
        throw std::runtime_error("optimize: the model returned a Jacobian of the wrong size");
      jac_u = jac * width.asDiagonal();
    }
    cached_u = u;
    cached_jac = need_jac;
  }

  // Values at many unit points (rows); invalidates the one-point cache.
  Eigen::MatrixXd eval_many(const Eigen::MatrixXd& U) {
    const Eigen::Index nr = static_cast<Eigen::Index>(problem.responses.size());
    Eigen::MatrixXd X(U.rows(), U.cols());
    for (Eigen::Index i = 0; i < U.rows(); ++i) X.row(i) = to_x(U.row(i).transpose()).transpose();
    Eigen::MatrixXd out;
    if (problem.evaluate_many) {
      out = problem.evaluate_many(X);
      evaluations += U.rows();
      if (out.rows() != U.rows() || out.cols() != nr)
        throw std::runtime_error("optimize: evaluate_many returned a " + std::to_string(out.rows()) + " x " +
                                 std::to_string(out.cols()) + " matrix, expected " + std::to_string(U.rows()) + " x " +
                                 std::to_string(nr));
    } else {
      out.resize(U.rows(), nr);
      Eigen::VectorXd v(nr);
      for (Eigen::Index i = 0; i < U.rows(); ++i) {
        problem.evaluate(X.row(i).transpose(), v, nullptr);
        ++evaluations;
        if (v.size() != nr) throw std::runtime_error("optimize: the model returned the wrong number of responses");
        out.row(i) = v.transpose();
      }
    }
    cached_u.resize(0);
    return out;
  }
  void set_values(const Eigen::VectorXd& v) {
    values = v;
    cached_u.resize(0);
  }

  double smooth(Eigen::VectorXd* grad_u) const {  // G = Σ w (r − t)²
    double g = 0.0;
    if (grad_u) grad_u->setZero(width.size());
    for (std::size_t k = 0; k < targets.size(); ++k) {
      const double r = values[target_index[k]] - targets[k].value;
      g += targets[k].weight * r * r;
      if (grad_u) *grad_u += 2.0 * targets[k].weight * r * jac_u.row(target_index[k]).transpose();
    }
    return g;
  }
  double F() const {
    double f = 0.0;
    for (std::size_t k = 0; k < targets.size(); ++k)
      f += targets[k].weight * std::abs(values[target_index[k]] - targets[k].value);
    return f;
  }
  // c_j(u) <= 0 form.
  double constraint(std::size_t j, Eigen::VectorXd* grad_u) const {
    const double r = values[constraint_index[j]];
    const double s = constraints[j].kind == ConstraintKind::less_equal ? 1.0 : -1.0;
    if (grad_u) *grad_u = s * jac_u.row(constraint_index[j]).transpose();
    return s * (r - constraints[j].bound);
  }
  double violation() const {
    double v = 0.0;
    for (std::size_t j = 0; j < constraints.size(); ++j) v = std::max(v, constraint(j, nullptr));
    return v;
  }
  std::map<std::string, double> named_point(const Eigen::VectorXd& u) const {
    std::map<std::string, double> m;
    const Eigen::VectorXd x = to_x(u);
    for (std::size_t j = 0; j < problem.variables.size(); ++j) m[problem.variables[j].name] = x[static_cast<Eigen::Index>(j)];
    return m;
  }
  std::map<std::string, double> named_responses() const {
    std::map<std::string, double> m;
    for (std::size_t k = 0; k < problem.responses.size(); ++k) m[problem.responses[k]] = values[static_cast<Eigen::Index>(k)];
    return m;
  }
};

struct ConstraintData {
  Scaled* s;
  std::size_t j;
  nlopt_opt opt;
};

double constraint_cb(unsigned n, const double* x, double* grad, void* data) {
  auto* c = static_cast<ConstraintData*>(data);
  try {
    const Eigen::Map<const Eigen::VectorXd> u(x, n);
    c->s->eval(u, grad != nullptr);
    Eigen::VectorXd g;
    const double v = c->s->constraint(c->j, grad ? &g : nullptr);
    if (grad) Eigen::Map<Eigen::VectorXd>(grad, n) = g;
    return v;
  } catch (const std::exception& e) {
    c->s->error = e.what();
    nlopt_force_stop(c->opt);
    return 0.0;
  }
}

struct ObjectiveData {
  Scaled* s;
  nlopt_opt opt;
};

// Exceptions must not cross NLopt's C frames: they are stored and the run is force-stopped.
double objective_safe_cb(unsigned n, const double* x, double* grad, void* data) {
  auto* o = static_cast<ObjectiveData*>(data);
  try {
    const Eigen::Map<const Eigen::VectorXd> u(x, n);
    o->s->eval(u, grad != nullptr);
    Eigen::VectorXd g;
    const double v = o->s->smooth(grad ? &g : nullptr);
    if (grad) Eigen::Map<Eigen::VectorXd>(grad, n) = g;
    return v;
  } catch (const std::exception& e) {
    o->s->error = e.what();
    nlopt_force_stop(o->opt);
    return 0.0;
  }
}

Eigen::MatrixXd correlation(const Eigen::MatrixXd& P) {
  const Eigen::Index d = P.cols();
  Eigen::MatrixXd C = Eigen::MatrixXd::Constant(d, d, kNaN);
  if (P.rows() < 3) return C;
  const Eigen::MatrixXd Z = P.rowwise() - P.colwise().mean();
  const Eigen::VectorXd sd = Z.colwise().norm();
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = 0; j < d; ++j)
      if (sd[i] > 0 && sd[j] > 0) C(i, j) = Z.col(i).dot(Z.col(j)) / (sd[i] * sd[j]);
  return C;
}

nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
nlohmann::json mat(const Eigen::MatrixXd& m) {
  auto j = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    auto row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(num(m(r, c)));
    j.push_back(row);
  }
  return j;
}

}  // namespace

Target parse_target(std::string_view text) {
  const std::string t = trim(text);
  const auto eq = t.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::invalid_argument("target '" + t + "': expected RESPONSE=VALUE or RESPONSE=VALUE:WEIGHT (e.g. y=0.519)");
  Target target;
  target.response = trim(t.substr(0, eq));
  std::string rest = trim(t.substr(eq + 1));
  const auto colon = rest.find(':');
  if (colon != std::string::npos) {
    target.weight = parse_double(trim(rest.substr(colon + 1)), t, "weight");
    rest = trim(rest.substr(0, colon));
    if (!(target.weight > 0.0)) throw std::invalid_argument("target '" + t + "': weight must be > 0");
  }
  target.value = parse_double(rest, t, "value");
  return target;
}

Constraint parse_constraint(std::string_view text) {
  const std::string t = trim(text);
  Constraint c;
  std::size_t pos = t.find("<=");
  if (pos != std::string::npos) {
    c.kind = ConstraintKind::less_equal;
  } else if ((pos = t.find(">=")) != std::string::npos) {
    c.kind = ConstraintKind::greater_equal;
  } else {
    throw std::invalid_argument("constraint '" + t + "': expected RESPONSE<=BOUND or RESPONSE>=BOUND (e.g. 'y<=3')");
  }
  c.response = trim(t.substr(0, pos));
  if (c.response.empty()) throw std::invalid_argument("constraint '" + t + "': no response name");
  c.bound = parse_double(trim(t.substr(pos + 2)), t, "bound");
  return c;
}

double objective(const Eigen::VectorXd& values, const std::vector<std::string>& responses,
                 const std::vector<Target>& targets) {
  double f = 0.0;
  for (const auto& t : targets) {
    const auto it = std::find(responses.begin(), responses.end(), t.response);
    if (it == responses.end()) throw std::invalid_argument("objective: unknown response '" + t.response + "'");
    f += t.weight * std::abs(values[it - responses.begin()] - t.value);
  }
  return f;
}

OptimizeSummary optimize(const Problem& problem, const std::vector<Target>& targets,
                         const std::vector<Constraint>& constraints, const OptimizeOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  doe::validate(problem.variables);
  const int d = static_cast<int>(problem.variables.size());
  if (d == 0) throw std::invalid_argument("optimize: no variables");
  if (!problem.evaluate) throw std::invalid_argument("optimize: the problem has no evaluate function");
  if (targets.empty()) throw std::invalid_argument("optimize: no target (give at least one RESPONSE=VALUE)");
  if (o.starts < 1) throw std::invalid_argument("optimize: starts must be >= 1");
  if (!(o.tolerance > 0.0)) throw std::invalid_argument("optimize: tolerance must be > 0");
  if (o.max_evaluations < 1) throw std::invalid_argument("optimize: max_evaluations must be >= 1");
  if (o.near_optimal_samples < 0) throw std::invalid_argument("optimize: near_optimal_samples must be >= 0");
  std::string known;
  for (const auto& r : problem.responses) known += (known.empty() ? "" : ", ") + r;
  auto index_of = [&](const std::string& name, const char* what) {
    const auto it = std::find(problem.responses.begin(), problem.responses.end(), name);
    if (it == problem.responses.end())
      throw std::invalid_argument(std::string("optimize: ") + what + " names unknown response '" + name +
                                  "' (responses: " + known + ")");
    return static_cast<int>(it - problem.responses.begin());
  };
  Scaled s(problem, targets, constraints);
  for (const auto& t : targets) {
    if (!(t.weight > 0.0) || !std::isfinite(t.weight))
      throw std::invalid_argument("optimize: target " + t.response + " has weight " + std::to_string(t.weight) +
                                  " (must be > 0)");
    if (!std::isfinite(t.value)) throw std::invalid_argument("optimize: target " + t.response + " is not finite");
    s.target_index.push_back(index_of(t.response, "a target"));
  }
  for (const auto& c : constraints) {
    if (!std::isfinite(c.bound)) throw std::invalid_argument("optimize: constraint on " + c.response + ": bound not finite");
    s.constraint_index.push_back(index_of(c.response, "a constraint"));
  }
  s.lower.resize(d);
  s.width.resize(d);
  for (int j = 0; j < d; ++j) {
    s.lower[j] = problem.variables[j].lower;
    s.width[j] = problem.variables[j].upper - problem.variables[j].lower;
  }

  OptimizeSummary out;
  out.names = doe::names(problem.variables);
  out.targets = targets;
  out.constraints = constraints;
  out.starts = o.starts;

  // 1. Candidate sample and starts.
  const int nc = std::max({o.candidate_samples > 0 ? o.candidate_samples : std::max(256, 64 * d), o.starts});
  const Eigen::MatrixXd cand = doe::sobol_sequence(nc, d, true, o.seed);
  std::vector<double> cand_f(nc), cand_v(nc);
  const Eigen::MatrixXd cand_values = s.eval_many(cand);
  for (int i = 0; i < nc; ++i) {
    s.set_values(cand_values.row(i).transpose());
    cand_f[i] = s.F();
    cand_v[i] = s.violation();
  }
  std::vector<int> order(nc);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    const bool fa = cand_v[a] <= 0.0, fb = cand_v[b] <= 0.0;
    if (fa != fb) return fa;
    if (!fa && cand_v[a] != cand_v[b]) return cand_v[a] < cand_v[b];
    return cand_f[a] < cand_f[b];
  });
  const int n_best = (o.starts + 1) / 2;
  std::vector<int> starts(order.begin(), order.begin() + n_best);
  std::vector<double> min_dist(nc, std::numeric_limits<double>::infinity());
  auto update_dist = [&](int c) {
    for (int i = 0; i < nc; ++i) min_dist[i] = std::min(min_dist[i], (cand.row(i) - cand.row(c)).squaredNorm());
  };
  for (int c : starts) update_dist(c);
  while (static_cast<int>(starts.size()) < o.starts) {
    const int far = static_cast<int>(std::max_element(min_dist.begin(), min_dist.end()) - min_dist.begin());
    starts.push_back(far);
    update_dist(far);
  }

  // 2. Local SLSQP runs.
  std::vector<LocalOptimum> found;
  std::vector<Eigen::VectorXd> found_u;
  std::vector<double> lb(d, 0.0), ub(d, 1.0);
  for (std::size_t k = 0; k < starts.size(); ++k) {
    nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, static_cast<unsigned>(d));
    if (!opt) throw std::runtime_error("optimize: nlopt_create failed");
    ObjectiveData od{&s, opt};
    std::vector<ConstraintData> cd;
    cd.reserve(constraints.size());
    nlopt_set_lower_bounds(opt, lb.data());
    nlopt_set_upper_bounds(opt, ub.data());
    nlopt_set_min_objective(opt, objective_safe_cb, &od);
    for (std::size_t j = 0; j < constraints.size(); ++j) {
      cd.push_back({&s, j, opt});
      nlopt_add_inequality_constraint(opt, constraint_cb, &cd.back(), o.constraint_tolerance);
    }
    nlopt_set_xtol_rel(opt, o.xtol_rel);
    nlopt_set_ftol_abs(opt, o.ftol_abs);
    nlopt_set_maxeval(opt, o.max_evaluations);
    std::vector<double> u(d);
    for (int j = 0; j < d; ++j) u[j] = cand(starts[k], j);
    double g = 0.0;
    const long long before = s.evaluations;
    s.error.clear();
    const nlopt_result res = nlopt_optimize(opt, u.data(), &g);
    nlopt_destroy(opt);
    if (!s.error.empty()) throw std::runtime_error("optimize: model evaluation failed: " + s.error);
    Eigen::VectorXd uu = Eigen::Map<Eigen::VectorXd>(u.data(), d).cwiseMax(0.0).cwiseMin(1.0);
    s.eval(uu, false);
    LocalOptimum lo;
    lo.point = s.named_point(uu);
    lo.responses = s.named_responses();
    lo.objective = s.F();
    lo.max_violation = s.violation();
    double scale = 1.0;
    for (const auto& c : constraints) scale = std::max(scale, std::abs(c.bound));
    lo.feasible = lo.max_violation <= 1e-6 * scale;
    lo.start = static_cast<int>(k);
    lo.evaluations = static_cast<int>(s.evaluations - before);
    lo.stop_reason = result_name(res);
    // Merge with an optimum already found at (nearly) the same place.
    bool merged = false;
    for (std::size_t m = 0; m < found.size() && !merged; ++m)
      if ((found_u[m] - uu).norm() < o.distinct_distance) {
        merged = true;
        if (lo.objective < found[m].objective) {
          found[m] = lo;
          found_u[m] = uu;
        }
      }
    if (!merged) {
      found.push_back(lo);
      found_u.push_back(uu);
    }
  }
  std::vector<std::size_t> idx(found.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
    if (found[a].feasible != found[b].feasible) return found[a].feasible;
    if (!found[a].feasible) return found[a].max_violation < found[b].max_violation;
    return found[a].objective < found[b].objective;
  });
  for (auto i : idx) out.optima.push_back(found[i]);
  const LocalOptimum& best = out.optima.front();
  out.best = best.point;
  out.best_responses = best.responses;
  out.objective = best.objective;
  out.feasible = best.feasible;
  if (!best.feasible) out.warnings.push_back("no start reached a feasible point: the best point violates a constraint by " +
                                             std::to_string(best.max_violation));

  // 3. Near-optimal set.
  NearOptimalSet& no = out.near_optimal;
  no.names = out.names;
  no.tolerance = o.tolerance;
  no.samples = o.near_optimal_samples;
  no.ranges = Eigen::MatrixXd::Constant(d, 2, kNaN);
  no.correlation = Eigen::MatrixXd::Constant(d, d, kNaN);
  if (o.near_optimal_samples > 0) {
    const Eigen::MatrixXd U = doe::sobol_sequence(o.near_optimal_samples, d, true, o.seed + 0x9E3779B97F4A7C15ULL);
    std::vector<Eigen::VectorXd> kept;
    const Eigen::MatrixXd values = s.eval_many(U);
    for (Eigen::Index i = 0; i < U.rows(); ++i) {
      s.set_values(values.row(i).transpose());
      if (s.F() < o.tolerance && s.violation() <= 0.0) kept.push_back(s.to_x(U.row(i).transpose()));
    }
    no.count = static_cast<int>(kept.size());
    no.points.resize(no.count, d);
    for (int i = 0; i < no.count; ++i) no.points.row(i) = kept[i].transpose();
    if (no.count > 0) {
      no.ranges.col(0) = no.points.colwise().minCoeff().transpose();
      no.ranges.col(1) = no.points.colwise().maxCoeff().transpose();
    }
    no.correlation = correlation(no.points);
    if (no.count < 3)
      out.warnings.push_back("only " + std::to_string(no.count) + " of " + std::to_string(no.samples) +
                             " sampled points have F < " + std::to_string(o.tolerance) +
                             ": raise the tolerance or near_optimal_samples for ranges and correlations");
  }
  out.evaluations = s.evaluations;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

nlohmann::json OptimizeSummary::to_json() const {
  nlohmann::json j;
  j["best"] = best;
  j["objective"] = objective;
  j["feasible"] = feasible;
  j["best_responses"] = best_responses;
  auto opts = nlohmann::json::array();
  for (const auto& o : optima)
    opts.push_back({{"point", o.point},
                    {"objective", o.objective},
                    {"responses", o.responses},
                    {"feasible", o.feasible},
                    {"max_violation", o.max_violation},
                    {"start", o.start},
                    {"evaluations", o.evaluations},
                    {"stop_reason", o.stop_reason}});
  j["optima"] = opts;
  j["near_optimal"] = {{"count", near_optimal.count},
                       {"samples", near_optimal.samples},
                       {"tolerance", near_optimal.tolerance},
                       {"names", near_optimal.names},
                       {"ranges", mat(near_optimal.ranges)},
                       {"correlation", mat(near_optimal.correlation)}};
  auto tj = nlohmann::json::array();
  for (const auto& t : targets) tj.push_back({{"response", t.response}, {"value", t.value}, {"weight", t.weight}});
  j["targets"] = tj;
  auto cj = nlohmann::json::array();
  for (const auto& c : constraints)
    cj.push_back({{"response", c.response}, {"kind", c.kind == ConstraintKind::less_equal ? "<=" : ">="}, {"bound", c.bound}});
  j["constraints"] = cj;
  j["starts"] = starts;
  j["evaluations"] = evaluations;
  j["seconds"] = seconds;
  j["warnings"] = warnings;
  return j;
}

std::string OptimizeSummary::report() const {
  std::ostringstream os;
  char line[512];
  std::string tg;
  for (const auto& t : targets) {
    std::snprintf(line, sizeof line, "%s%s=%.6g", tg.empty() ? "" : ", ", t.response.c_str(), t.value);
    tg += line;
  }
  std::snprintf(line, sizeof line, "SLSQP: targets %s; %d starts, %zu distinct optima, %lld evaluations, %.2f s\n",
                tg.c_str(), starts, optima.size(), evaluations, seconds);
  os << line;
  std::snprintf(line, sizeof line, "  best objective F = %.6g%s\n", objective, feasible ? "" : " (INFEASIBLE)");
  os << line;
  for (const auto& [k, v] : best) {
    std::snprintf(line, sizeof line, "    %-16s = %.6g\n", k.c_str(), v);
    os << line;
  }
  for (const auto& [k, v] : best_responses) {
    std::snprintf(line, sizeof line, "    response %-7s = %.6g\n", k.c_str(), v);
    os << line;
  }
  const auto& no = near_optimal;
  if (no.samples > 0) {
    std::snprintf(line, sizeof line, "  near-optimal set: %d of %d sampled points with F < %.3g\n", no.count, no.samples,
                  no.tolerance);
    os << line;
    for (std::size_t i = 0; i < no.names.size() && no.count > 0; ++i) {
      std::snprintf(line, sizeof line, "    %-16s in [%.6g, %.6g]\n", no.names[i].c_str(),
                    no.ranges(static_cast<Eigen::Index>(i), 0), no.ranges(static_cast<Eigen::Index>(i), 1));
      os << line;
    }
  }
  for (const auto& w : warnings) os << "  warning: " << w << "\n";
  return os.str();
}

}  // namespace prestretch::optimizer
