#pragma once
// Shared by `prestretch sobol` and `prestretch optimize`: which variables a backend is driven over
// (--var overrides), evaluating a matrix of points through a backend, and a Problem for the
// optimizer with analytic gradients where the backend has them.
#include <Eigen/Dense>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "doe/design.hpp"
#include "fe_backend/analytic.hpp"
#include "fe_backend/backend.hpp"
#include "fe_backend/registry.hpp"
#include "fe_backend/surrogate_backend.hpp"
#include "optimizer/slsqp.hpp"

namespace prestretch::cli {

inline std::string join_names(const std::vector<std::string>& items) {
  std::string s;
  for (const auto& i : items) s += (s.empty() ? "" : ", ") + i;
  return s;
}

struct DrivenVariables {
  std::vector<doe::Variable> active;   // the ones sampled / optimised, in this order
  fe_backend::NamedValues fixed;       // backend variables not named by --var: held at mid-range
};

// Backend variables by default. With --var NAME=LO:HI: for a backend that declares variables, each
// NAME must be one of them (new bounds), the others are held at the middle of their range; for a
// backend without declared variables (an external program) the --var list defines them.
inline DrivenVariables driven_variables(const fe_backend::Backend& backend, const std::vector<std::string>& var_specs) {
  DrivenVariables dv;
  const auto own = backend.variables();
  if (var_specs.empty()) {
    if (own.empty())
      throw std::invalid_argument("backend '" + backend.name() +
                                  "' declares no variables: give them with --var NAME=LO:HI (one per variable)");
    dv.active = own;
    return dv;
  }
  for (const auto& spec : var_specs) dv.active.push_back(doe::parse_variable(spec));
  doe::validate(dv.active);
  if (!own.empty()) {
    std::vector<std::string> own_names = doe::names(own);
    std::set<std::string> given;
    for (const auto& v : dv.active) {
      if (std::find(own_names.begin(), own_names.end(), v.name) == own_names.end())
        throw std::invalid_argument("--var " + v.name + ": backend '" + backend.name() + "' has no variable '" + v.name +
                                    "' (variables: " + join_names(own_names) + ")");
      given.insert(v.name);
    }
    for (const auto& v : own)
      if (!given.count(v.name)) dv.fixed[v.name] = 0.5 * (v.lower + v.upper);
  }
  return dv;
}

// Evaluates the rows of X (physical units, dv.active order) in one evaluate_batch call and returns
// n x responses.size(). Throws std::runtime_error with the count and the first failure.
inline Eigen::MatrixXd evaluate_points(fe_backend::Backend& backend, const DrivenVariables& dv, const Eigen::MatrixXd& X,
                                       const std::vector<std::string>& responses) {
  std::vector<fe_backend::NamedValues> points(static_cast<std::size_t>(X.rows()), dv.fixed);
  for (Eigen::Index i = 0; i < X.rows(); ++i)
    for (std::size_t j = 0; j < dv.active.size(); ++j)
      points[static_cast<std::size_t>(i)][dv.active[j].name] = X(i, static_cast<Eigen::Index>(j));
  const auto ev = backend.evaluate_batch(points);
  if (ev.size() != points.size())
    throw std::runtime_error("backend '" + backend.name() + "' returned " + std::to_string(ev.size()) +
                             " evaluations for " + std::to_string(points.size()) + " points");
  Eigen::MatrixXd out(X.rows(), static_cast<Eigen::Index>(responses.size()));
  std::size_t failed = 0;
  std::string first;
  for (std::size_t i = 0; i < ev.size(); ++i) {
    if (ev[i].status != fe_backend::Status::ok) {
      if (failed++ == 0) first = "point " + std::to_string(i + 1) + ": " + ev[i].message;
      continue;
    }
    for (std::size_t k = 0; k < responses.size(); ++k) {
      const auto it = ev[i].responses.find(responses[k]);
      if (it == ev[i].responses.end()) {
        std::vector<std::string> have;
        for (const auto& [name, v] : ev[i].responses) have.push_back(name);
        throw std::invalid_argument("backend '" + backend.name() + "' returned no response '" + responses[k] +
                                    "' (responses: " + join_names(have) + ")");
      }
      out(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) = it->second;
    }
  }
  if (failed > 0)
    throw std::runtime_error(std::to_string(failed) + " of " + std::to_string(ev.size()) +
                             " evaluations failed; first: " + first);
  return out;
}

// The response names of a backend; for one that only knows them after a run (batch), the centre of
// the box is evaluated once to find out.
inline std::vector<std::string> backend_responses(fe_backend::Backend& backend, const DrivenVariables& dv) {
  auto r = backend.responses();
  if (!r.empty()) return r;
  std::vector<fe_backend::NamedValues> centre(1, dv.fixed);
  for (const auto& v : dv.active) centre[0][v.name] = 0.5 * (v.lower + v.upper);
  const auto ev = backend.evaluate_batch(centre);
  if (ev.empty() || ev[0].status != fe_backend::Status::ok)
    throw std::runtime_error("backend '" + backend.name() + "' failed at the centre of the box: " +
                             (ev.empty() ? std::string("no result") : ev[0].message));
  for (const auto& [name, v] : ev[0].responses) r.push_back(name);
  return r;
}

// Optimizer problem over dv.active. Gradients: analytic for model: (RbfModel::gradient) and analytic:
// backends; central finite differences (step 1e-6 of the range, one-sided at a bound, all 2d + 1
// points in one batch) for any other backend.
inline optimizer::Problem make_problem(fe_backend::Backend& backend, const DrivenVariables& dv,
                                       const std::vector<std::string>& responses) {
  optimizer::Problem p;
  p.variables = dv.active;
  p.responses = responses;
  const Eigen::Index d = static_cast<Eigen::Index>(dv.active.size());
  // Position of each active variable in the backend's own variable vector.
  auto full_point = [&dv](const std::vector<doe::Variable>& own, const Eigen::VectorXd& x) {
    Eigen::VectorXd full(static_cast<Eigen::Index>(own.size()));
    for (std::size_t j = 0; j < own.size(); ++j) {
      const auto it = dv.fixed.find(own[j].name);
      if (it != dv.fixed.end()) {
        full[static_cast<Eigen::Index>(j)] = it->second;
        continue;
      }
      for (std::size_t a = 0; a < dv.active.size(); ++a)
        if (dv.active[a].name == own[j].name) full[static_cast<Eigen::Index>(j)] = x[static_cast<Eigen::Index>(a)];
    }
    return full;
  };
  auto active_columns = [&dv](const std::vector<doe::Variable>& own) {
    std::vector<Eigen::Index> cols;
    for (const auto& a : dv.active)
      for (std::size_t j = 0; j < own.size(); ++j)
        if (own[j].name == a.name) cols.push_back(static_cast<Eigen::Index>(j));
    return cols;
  };
  if (auto* sb = dynamic_cast<fe_backend::SurrogateBackend*>(&backend)) {
    const auto own = sb->variables();
    const auto cols = active_columns(own);
    p.evaluate = [sb, own, cols, full_point, d](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
      const Eigen::VectorXd full = full_point(own, x);
      v = Eigen::VectorXd::Constant(1, sb->model().predict(full));
      if (J) {
        const Eigen::VectorXd g = sb->model().gradient(full);
        J->resize(1, d);
        for (Eigen::Index a = 0; a < d; ++a) (*J)(0, a) = g[cols[static_cast<std::size_t>(a)]];
      }
    };
    p.evaluate_many = [sb, own, full_point](const Eigen::MatrixXd& X) {
      Eigen::MatrixXd F(X.rows(), static_cast<Eigen::Index>(own.size()));
      for (Eigen::Index i = 0; i < X.rows(); ++i) F.row(i) = full_point(own, X.row(i).transpose()).transpose();
      return Eigen::MatrixXd(sb->model().predict(F));
    };
    return p;
  }
  if (auto* ab = dynamic_cast<fe_backend::AnalyticBackend*>(&backend)) {
    const auto own = ab->variables();
    const auto cols = active_columns(own);
    p.evaluate = [ab, own, cols, full_point, d](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
      const Eigen::VectorXd full = full_point(own, x);
      v = Eigen::VectorXd::Constant(1, ab->value(full));
      if (J) {
        const Eigen::VectorXd g = ab->gradient(full);
        J->resize(1, d);
        for (Eigen::Index a = 0; a < d; ++a) (*J)(0, a) = g[cols[static_cast<std::size_t>(a)]];
      }
    };
    return p;
  }
  fe_backend::Backend* b = &backend;
  const DrivenVariables dvc = dv;
  p.evaluate = [b, dvc, responses, d](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
    Eigen::MatrixXd X(J ? 2 * d + 1 : 1, d);
    X.row(0) = x.transpose();
    std::vector<double> step(static_cast<std::size_t>(d), 0.0);
    if (J)
      for (Eigen::Index j = 0; j < d; ++j) {
        const auto& var = dvc.active[static_cast<std::size_t>(j)];
        const double h = 1e-6 * (var.upper - var.lower);
        const double hi = std::min(x[j] + h, var.upper), lo = std::max(x[j] - h, var.lower);
        X.row(1 + 2 * j) = x.transpose();
        X.row(2 + 2 * j) = x.transpose();
        X(1 + 2 * j, j) = hi;
        X(2 + 2 * j, j) = lo;
        step[static_cast<std::size_t>(j)] = hi - lo;
      }
    const Eigen::MatrixXd R = evaluate_points(*b, dvc, X, responses);
    v = R.row(0).transpose();
    if (J) {
      J->resize(static_cast<Eigen::Index>(responses.size()), d);
      for (Eigen::Index j = 0; j < d; ++j)
        J->col(j) = (R.row(1 + 2 * j) - R.row(2 + 2 * j)).transpose() / step[static_cast<std::size_t>(j)];
    }
  };
  p.evaluate_many = [b, dvc, responses](const Eigen::MatrixXd& X) { return evaluate_points(*b, dvc, X, responses); };
  return p;
}

}  // namespace prestretch::cli
