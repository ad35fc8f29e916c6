#include "fe_backend/surrogate_backend.hpp"

#include <chrono>
#include <cmath>

namespace prestretch::fe_backend {

SurrogateBackend::SurrogateBackend(const std::filesystem::path& model_file)
    : model_(surrogate::RbfModel::load(model_file)), label_(model_file.string()) {}

SurrogateBackend::SurrogateBackend(surrogate::RbfModel model, std::string label)
    : model_(std::move(model)), label_(std::move(label)) {}

Evaluation SurrogateBackend::evaluate(const NamedValues& point) { return evaluate_batch({point}).front(); }

std::vector<Evaluation> SurrogateBackend::evaluate_batch(const std::vector<NamedValues>& points) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto& vars = model_.variables();
  const Eigen::Index d = static_cast<Eigen::Index>(vars.size());
  std::vector<Evaluation> out(points.size());
  // Points that are well formed go through the batch predict in one go.
  std::vector<std::size_t> good;
  Eigen::MatrixXd X(static_cast<Eigen::Index>(points.size()), d);
  for (std::size_t r = 0; r < points.size(); ++r) {
    bool ok = true;
    bool extrapolated = false;
    for (Eigen::Index j = 0; j < d && ok; ++j) {
      const auto& v = vars[static_cast<std::size_t>(j)];
      const auto it = points[r].find(v.name);
      if (it == points[r].end()) {
        out[r].status = Status::failed;
        out[r].message = name() + ": the point has no variable '" + v.name + "'";
        ok = false;
      } else if (!std::isfinite(it->second)) {
        out[r].status = Status::failed;
        out[r].message = name() + ": variable '" + v.name + "' is not finite";
        ok = false;
      } else {
        X(static_cast<Eigen::Index>(good.size()), j) = it->second;
        extrapolated = extrapolated || it->second < v.lower || it->second > v.upper;
      }
    }
    if (ok) {
      good.push_back(r);
      out[r].diagnostics["extrapolated"] = extrapolated;
    }
  }
  if (!good.empty()) {
    const Eigen::VectorXd y = model_.predict(Eigen::MatrixXd(X.topRows(static_cast<Eigen::Index>(good.size()))));
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (std::size_t k = 0; k < good.size(); ++k) {
      out[good[k]].responses[model_.response()] = y[static_cast<Eigen::Index>(k)];
      out[good[k]].wall_seconds = secs / static_cast<double>(good.size());
    }
  }
  return out;
}

}  // namespace prestretch::fe_backend
