#include "study/analysis.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "study/report.hpp"

namespace prestretch::study {
using fe_backend::NamedValues;

namespace {

Eigen::VectorXd as_vector(const NamedValues& v, const std::vector<doe::Variable>& vars) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(vars.size()));
  for (std::size_t j = 0; j < vars.size(); ++j) x(static_cast<Eigen::Index>(j)) = v.at(vars[j].name);
  return x;
}

Eigen::VectorXd to_unit_vector(const NamedValues& v, const std::vector<doe::Variable>& vars) {
  Eigen::VectorXd u = as_vector(v, vars);
  for (std::size_t j = 0; j < vars.size(); ++j)
    u(static_cast<Eigen::Index>(j)) = (u(static_cast<Eigen::Index>(j)) - vars[j].lower) / (vars[j].upper - vars[j].lower);
  return u;
}

std::vector<optimizer::Target> targets_of(const StudyDefinition& def) {
  std::vector<optimizer::Target> out;
  for (const auto& t : def.targets) out.push_back({t.response, t.value, t.weight});
  return out;
}

std::vector<optimizer::Constraint> constraints_of(const StudyDefinition& def) {
  std::vector<optimizer::Constraint> out;
  for (const auto& c : def.constraints) {
    if (c.lower) out.push_back({c.response, optimizer::ConstraintKind::greater_equal, *c.lower});
    if (c.upper) out.push_back({c.response, optimizer::ConstraintKind::less_equal, *c.upper});
  }
  return out;
}

// F of eq. (13) for named responses; NaN when a targeted response is missing.
double objective_of(const StudyDefinition& def, const NamedValues& responses) {
  double f = 0.0;
  for (const auto& t : def.targets) {
    auto it = responses.find(t.response);
    if (it == responses.end()) return std::numeric_limits<double>::quiet_NaN();
    f += t.weight * std::abs(it->second - t.value);
  }
  return f;
}

NamedValues predict_all(const std::vector<ResponseFit>& fits, const NamedValues& point,
                        const std::vector<doe::Variable>& vars) {
  NamedValues out;
  const Eigen::VectorXd x = as_vector(point, vars);
  for (const auto& f : fits) out[f.response] = f.model.predict(x);
  return out;
}

nlohmann::json named(const NamedValues& v) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, x] : v) j[k] = std::isfinite(x) ? nlohmann::json(x) : nlohmann::json();
  return j;
}

NamedValues from_named(const nlohmann::json& j) {
  NamedValues out;
  for (const auto& [k, x] : j.items())
    if (x.is_number()) out[k] = x.get<double>();
  return out;
}

double json_number(const nlohmann::json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : std::numeric_limits<double>::quiet_NaN();
}

// The sampled (doe/import) done points nearest the optimum, in unit-cube distance.
std::vector<std::pair<double, const PointRecord*>> closest_points(const std::vector<PointRecord>& points,
                                                                  const NamedValues& best,
                                                                  const std::vector<doe::Variable>& vars, int count) {
  std::vector<std::pair<double, const PointRecord*>> out;
  const Eigen::VectorXd ub = to_unit_vector(best, vars);
  for (const auto& p : points)
    if ((p.stage == "doe" || p.stage == "import") && p.status == PointStatus::done)
      out.emplace_back((to_unit_vector(p.values, vars) - ub).norm(), &p);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  if (static_cast<int>(out.size()) > count) out.resize(static_cast<std::size_t>(count));
  return out;
}

}  // namespace

const ResponseFit* Analysis::fit(const std::string& response) const {
  for (const auto& f : fits)
    if (f.response == response) return &f;
  return nullptr;
}

std::vector<PointRecord> training_points(const std::vector<PointRecord>& points, const std::vector<doe::Variable>& vars) {
  std::vector<PointRecord> out;
  std::vector<Eigen::VectorXd> seen;
  for (const auto& p : points) {
    if (p.status != PointStatus::done) continue;
    if (p.stage != "doe" && p.stage != "import" && p.stage != "verify") continue;
    const Eigen::VectorXd u = to_unit_vector(p.values, vars);
    // An infill point equal to an earlier point (the optimum on a sampled point) would make the
    // RBF system singular: keep the first.
    bool duplicate = false;
    for (const auto& s : seen)
      if ((s - u).norm() < 1e-10) duplicate = true;
    if (duplicate) continue;
    seen.push_back(u);
    out.push_back(p);
  }
  return out;
}

std::vector<ResponseFit> fit_responses(const StudyDefinition& def, const std::vector<PointRecord>& training,
                                       std::vector<std::string>& warnings) {
  std::vector<ResponseFit> fits;
  const auto& vars = def.variables;
  surrogate::RbfOptions opt;
  opt.anisotropic = def.surrogate.anisotropic;
  opt.smoothing = def.surrogate.smoothing ? surrogate::Smoothing::automatic : surrogate::Smoothing::off;
  for (const auto& r : def.responses) {
    std::vector<const PointRecord*> rows;
    for (const auto& p : training)
      if (p.responses.count(r) && std::isfinite(p.responses.at(r))) rows.push_back(&p);
    Eigen::MatrixXd X(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(vars.size()));
    Eigen::VectorXd y(static_cast<Eigen::Index>(rows.size()));
    ResponseFit fit;
    fit.response = r;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      X.row(static_cast<Eigen::Index>(i)) = as_vector(rows[i]->values, vars).transpose();
      y(static_cast<Eigen::Index>(i)) = rows[i]->responses.at(r);
      fit.point_ids.push_back(rows[i]->id);
    }
    try {
      fit.model = surrogate::fit_rbf(X, y, vars, r, opt, &fit.accuracy);
      for (const auto& w : fit.accuracy.warnings) warnings.push_back("surrogate of " + r + ": " + w);
      fits.push_back(std::move(fit));
    } catch (const std::exception& e) {
      warnings.push_back("no surrogate of " + r + ": " + e.what());
    }
  }
  return fits;
}

std::optional<optimizer::OptimizeSummary> optimize_on(const StudyDefinition& def, const std::vector<ResponseFit>& fits,
                                                      const std::vector<PointRecord>& training,
                                                      std::vector<std::string>& warnings) {
  if (def.targets.empty()) return std::nullopt;
  optimizer::Problem problem;
  problem.variables = def.variables;
  std::vector<const surrogate::RbfModel*> models;
  for (const auto& f : fits) {
    problem.responses.push_back(f.response);
    models.push_back(&f.model);
  }
  for (const auto& t : def.targets)
    if (std::find(problem.responses.begin(), problem.responses.end(), t.response) == problem.responses.end()) {
      warnings.push_back("no optimization: response '" + t.response + "' has no surrogate");
      return std::nullopt;
    }
  for (const auto& c : def.constraints)
    if (std::find(problem.responses.begin(), problem.responses.end(), c.response) == problem.responses.end()) {
      warnings.push_back("no optimization: constrained response '" + c.response + "' has no surrogate");
      return std::nullopt;
    }
  problem.evaluate = [models](const Eigen::VectorXd& x, Eigen::VectorXd& values, Eigen::MatrixXd* jac) {
    values.resize(static_cast<Eigen::Index>(models.size()));
    if (jac) jac->resize(static_cast<Eigen::Index>(models.size()), x.size());
    for (std::size_t k = 0; k < models.size(); ++k) {
      values(static_cast<Eigen::Index>(k)) = models[k]->predict(x);
      if (jac) jac->row(static_cast<Eigen::Index>(k)) = models[k]->gradient(x).transpose();
    }
  };
  // A target no sampled value comes near: the metamodel would be extrapolating to reach it.
  for (const auto& t : def.targets) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& p : training)
      if (p.responses.count(t.response)) {
        lo = std::min(lo, p.responses.at(t.response));
        hi = std::max(hi, p.responses.at(t.response));
      }
    if (std::isfinite(lo) && (t.value < lo || t.value > hi)) {
      std::ostringstream s;
      s << "target " << t.response << " = " << t.value << " lies outside the sampled range [" << lo << ", " << hi
        << "]: the optimum is an extrapolation of the metamodel";
      warnings.push_back(s.str());
    }
  }
  optimizer::OptimizeOptions opt;
  opt.starts = def.optimizer.starts;
  opt.seed = def.optimizer.seed;
  opt.tolerance = def.optimizer.near_optimal > 0 ? def.optimizer.near_optimal : def.verification.tolerance;
  opt.near_optimal_samples = def.optimizer.near_optimal_samples;
  auto summary = optimizer::optimize(problem, targets_of(def), constraints_of(def), opt);
  for (const auto& w : summary.warnings) warnings.push_back("optimizer: " + w);
  return summary;
}

std::vector<ResponseRange> response_ranges(const std::vector<PointRecord>& points, const StudyDefinition& def) {
  std::vector<ResponseRange> out;
  for (const std::string& response : def.responses) {
    ResponseRange r;
    r.response = response;
    for (const Target& t : def.targets)
      if (t.response == response) r.target = t.value;
    std::vector<double> values;
    for (const PointRecord& p : points) {
      if (p.status != PointStatus::done || (p.stage != "doe" && p.stage != "import")) continue;
      const auto it = p.responses.find(response);
      if (it == p.responses.end() || !std::isfinite(it->second)) continue;
      values.push_back(it->second);
      if (r.target) {
        if (it->second < *r.target) ++r.below;
        if (it->second > *r.target) ++r.above;
      }
    }
    r.points = static_cast<int>(values.size());
    if (!values.empty()) {
      std::sort(values.begin(), values.end());
      const std::size_t n = values.size();
      r.min = values.front();
      r.max = values.back();
      r.median = n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
    }
    out.push_back(r);
  }
  return out;
}

Analysis assemble(const Store& store, const StudyDefinition& def) {
  Analysis a;
  a.variables = doe::names(def.variables);
  a.responses = def.responses;
  const auto points = store.points();
  for (const auto& p : points)
    if (p.status == PointStatus::failed) ++a.failed_points;
  a.ranges = response_ranges(points, def);
  const auto training = training_points(points, def.variables);
  a.training_points = static_cast<int>(training.size());
  a.fits = fit_responses(def, training, a.warnings);
  if (def.sobol.enabled) {
    const int d = static_cast<int>(def.variables.size());
    for (const auto& f : a.fits) {
      sensitivity::SobolOptions so;
      so.evaluations = def.sobol.samples * (d + 2);
      so.seed = def.sobol.seed;
      so.bootstrap = def.sobol.bootstrap;
      so.confidence = def.sobol.confidence;
      const auto& vars = def.variables;
      const auto* model = &f.model;
      try {
        a.sobol[f.response] = sensitivity::sobol_indices(
            [&](const Eigen::MatrixXd& u) { return Eigen::VectorXd(model->predict(doe::to_physical(u, vars))); },
            a.variables, so);
        for (const auto& w : a.sobol[f.response].warnings) a.warnings.push_back("sobol of " + f.response + ": " + w);
      } catch (const std::exception& e) {
        a.warnings.push_back("no Sobol indices of " + f.response + ": " + e.what());
      }
    }
  }
  a.optimum = optimize_on(def, a.fits, training, a.warnings);
  // Verification steps and reruns as recorded.
  for (const auto& p : points) {
    if (p.stage == "verify") {
      VerificationStep s;
      s.iteration = p.iteration;
      s.point_id = p.id;
      s.point = p.values;
      s.status = to_string(p.status);
      if (auto m = store.meta("verify:" + std::to_string(p.iteration))) {
        s.predicted = from_named(m->value("predicted", nlohmann::json::object()));
        s.f_sm = json_number(*m, "f_sm");
      }
      s.actual = p.responses;
      s.f_fm = p.status == PointStatus::done ? objective_of(def, p.responses) : std::numeric_limits<double>::quiet_NaN();
      s.verified = p.status == PointStatus::done && s.f_fm <= def.verification.tolerance;
      if (s.verified) a.verified = true;
      a.verification.push_back(s);
    } else if (p.stage == "rerun") {
      RerunPoint r;
      r.rank = p.iteration;
      r.rerun_id = p.id;
      r.point = p.values;
      r.rerun = p.responses;
      r.status = to_string(p.status);
      if (auto m = store.meta("rerun:" + std::to_string(p.iteration))) {
        r.source_id = m->value("source_id", std::int64_t{0});
        r.distance = json_number(*m, "distance");
      }
      if (auto src = store.point(r.source_id)) r.original = src->responses;
      r.predicted = predict_all(a.fits, r.point, def.variables);
      r.f_original = objective_of(def, r.original);
      r.f_rerun = p.status == PointStatus::done ? objective_of(def, r.rerun) : std::numeric_limits<double>::quiet_NaN();
      a.reruns.push_back(r);
    }
  }
  return a;
}

Analysis run_verification(Store& store, const PreparedStudy& study, int jobs, const RunOptions& options) {
  const auto& def = study.definition;
  int evaluated = 0;
  std::vector<std::string> loop_warnings;
  const int max_attempts = def.run.max_attempts;
  if (!def.targets.empty()) {
    for (int k = 0; k < def.verification.budget; ++k) {
      auto rec = store.find("verify", k);
      if (!rec) {
        std::vector<std::string> w;
        const auto training = training_points(store.points(), def.variables);
        const auto fits = fit_responses(def, training, w);
        const auto opt = optimize_on(def, fits, training, w);
        if (!opt) {
          loop_warnings.insert(loop_warnings.end(), w.begin(), w.end());
          break;
        }
        store.set_meta("verify:" + std::to_string(k),
                       {{"predicted", named(opt->best_responses)}, {"f_sm", opt->objective}});
        store.add_points("verify", {NamedValues(opt->best.begin(), opt->best.end())}, k);
        rec = store.find("verify", k);
      }
      if (rec->status != PointStatus::done) {
        if (runnable(*rec, max_attempts, options.retry_failed))
          evaluated += evaluate_points(store, study, {rec->id}, jobs, options).evaluated;
        rec = store.find("verify", k);
      }
      if (rec->status != PointStatus::done) {
        loop_warnings.push_back("verification point " + std::to_string(rec->id) + " failed: " + rec->message);
        break;
      }
      if (objective_of(def, rec->responses) <= def.verification.tolerance) break;
    }
  }
  // Reruns of the sampled points nearest the final optimum.
  if (def.verification.rerun_closest > 0 && !def.targets.empty()) {
    std::vector<std::string> w;
    const auto points = store.points();
    const auto training = training_points(points, def.variables);
    const auto fits = fit_responses(def, training, w);
    const auto opt = optimize_on(def, fits, training, w);
    if (opt) {
      const auto near = closest_points(points, NamedValues(opt->best.begin(), opt->best.end()), def.variables,
                                       def.verification.rerun_closest);
      std::vector<std::int64_t> ids;
      for (std::size_t r = 0; r < near.size(); ++r) {
        auto rec = store.find("rerun", static_cast<int>(r));
        if (!rec) {
          store.set_meta("rerun:" + std::to_string(r), {{"source_id", near[r].second->id}, {"distance", near[r].first}});
          store.add_points("rerun", {near[r].second->values}, static_cast<int>(r));
          rec = store.find("rerun", static_cast<int>(r));
        }
        if (runnable(*rec, max_attempts, options.retry_failed)) ids.push_back(rec->id);
      }
      evaluated += evaluate_points(store, study, ids, jobs, options).evaluated;
    }
  }
  Analysis a = assemble(store, def);
  a.evaluated = evaluated;
  a.warnings.insert(a.warnings.begin(), loop_warnings.begin(), loop_warnings.end());
  if (!def.targets.empty() && def.verification.budget > 0 && !a.verified)
    a.warnings.push_back("the optimum is not verified: F_FM stayed above the tolerance within the budget of " +
                         std::to_string(def.verification.budget) + " infill evaluations");
  write_report(def.output, def, store.points(), a);
  return a;
}

nlohmann::json Analysis::to_json() const {
  nlohmann::json j;
  j["variables"] = variables;
  j["responses"] = responses;
  j["training_points"] = training_points;
  j["failed_points"] = failed_points;
  j["fits"] = nlohmann::json::array();
  for (const auto& f : fits) {
    nlohmann::json fj = f.accuracy.to_json();
    fj["response"] = f.response;
    fj["point_ids"] = f.point_ids;
    j["fits"].push_back(fj);
  }
  j["ranges"] = nlohmann::json::array();
  for (const auto& r : ranges) {
    nlohmann::json rj{{"response", r.response}, {"points", r.points}};
    if (r.points > 0) rj.update({{"min", r.min}, {"median", r.median}, {"max", r.max}});
    if (r.target) rj.update({{"target", *r.target}, {"below", r.below}, {"above", r.above}});
    j["ranges"].push_back(rj);
  }
  j["sobol"] = nlohmann::json::object();
  for (const auto& [r, s] : sobol) j["sobol"][r] = s.to_json();
  j["optimum"] = optimum ? optimum->to_json() : nlohmann::json();
  j["verification"] = nlohmann::json::array();
  for (const auto& s : verification)
    j["verification"].push_back({{"iteration", s.iteration}, {"point_id", s.point_id}, {"point", named(s.point)},
                                 {"predicted", named(s.predicted)}, {"actual", named(s.actual)},
                                 {"f_sm", std::isfinite(s.f_sm) ? nlohmann::json(s.f_sm) : nlohmann::json()},
                                 {"f_fm", std::isfinite(s.f_fm) ? nlohmann::json(s.f_fm) : nlohmann::json()},
                                 {"status", s.status}, {"verified", s.verified}});
  j["verified"] = verified;
  j["reruns"] = nlohmann::json::array();
  for (const auto& r : reruns)
    j["reruns"].push_back({{"rank", r.rank}, {"source_id", r.source_id}, {"rerun_id", r.rerun_id},
                           {"distance", r.distance}, {"point", named(r.point)}, {"original", named(r.original)},
                           {"rerun", named(r.rerun)}, {"predicted", named(r.predicted)},
                           {"f_original", std::isfinite(r.f_original) ? nlohmann::json(r.f_original) : nlohmann::json()},
                           {"f_rerun", std::isfinite(r.f_rerun) ? nlohmann::json(r.f_rerun) : nlohmann::json()},
                           {"status", r.status}});
  j["warnings"] = warnings;
  return j;
}

std::string Analysis::report() const {
  std::ostringstream s;
  s << "training points: " << training_points << " (failed points excluded: " << failed_points << ")\n";
  for (const auto& r : ranges) {
    if (r.points == 0) continue;
    char buf[240];
    std::snprintf(buf, sizeof buf, "  %s over %d design points: %.6g ... %.6g (median %.6g)", r.response.c_str(), r.points,
                  r.min, r.max, r.median);
    s << buf;
    if (r.target) s << "; target " << *r.target << ": " << r.below << " below, " << r.above << " above";
    s << "\n";
  }
  for (const auto& f : fits) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "  %s: R2 %.6f  RMS %.4g  LOO RMS %.4g  LOO R2 %.6f  shape %.4g\n", f.response.c_str(),
                  f.accuracy.r2, f.accuracy.rms, f.accuracy.loo_rms, f.accuracy.loo_r2, f.accuracy.shape);
    s << buf;
  }
  for (const auto& [r, idx] : sobol) {
    s << "Sobol indices of " << r << ":\n";
    for (std::size_t i = 0; i < idx.names.size(); ++i) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "  %-12s S %.4f [%.4f, %.4f]  T %.4f [%.4f, %.4f]\n", idx.names[i].c_str(),
                    idx.first(static_cast<Eigen::Index>(i)), idx.first_ci(static_cast<Eigen::Index>(i), 0),
                    idx.first_ci(static_cast<Eigen::Index>(i), 1), idx.total(static_cast<Eigen::Index>(i)),
                    idx.total_ci(static_cast<Eigen::Index>(i), 0), idx.total_ci(static_cast<Eigen::Index>(i), 1));
      s << buf;
    }
  }
  if (optimum) {
    s << "optimum on the metamodel: F_SM = " << optimum->objective << " at";
    for (const auto& [k, v] : optimum->best) s << " " << k << "=" << v;
    s << "\n";
  }
  for (const auto& v : verification)
    s << "  verify " << v.iteration << ": F_SM " << v.f_sm << "  F_FM " << v.f_fm << (v.verified ? "  verified" : "")
      << " (" << v.status << ")\n";
  for (const auto& w : warnings) s << "warning: " << w << "\n";
  return s.str();
}

}  // namespace prestretch::study
