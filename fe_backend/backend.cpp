#include "fe_backend/backend.hpp"

namespace prestretch::fe_backend {

std::vector<Evaluation> Backend::evaluate_batch(const std::vector<NamedValues>& points) {
  std::vector<Evaluation> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(evaluate(p));
  return out;
}

}  // namespace prestretch::fe_backend
