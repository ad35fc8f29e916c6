#include "doe/design.hpp"

#include <cmath>
#include <set>
#include <stdexcept>
#include <string>

namespace prestretch::doe {

namespace {
double parse_bound(std::string_view text, std::string_view spec) {
  std::string s(text);
  std::size_t used = 0;
  double value = 0.0;
  try {
    value = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size() || !std::isfinite(value))
    throw std::invalid_argument("variable '" + std::string(spec) + "': bound '" + s +
                                "' is not a finite number");
  return value;
}
}  // namespace

Variable parse_variable(std::string_view spec) {
  const auto eq = spec.find('=');
  const auto colon = spec.find(':', eq == std::string_view::npos ? 0 : eq);
  if (eq == std::string_view::npos || colon == std::string_view::npos || eq == 0)
    throw std::invalid_argument("variable '" + std::string(spec) +
                                "': expected name=lower:upper, e.g. bi=0.05:0.45");
  Variable v{std::string(spec.substr(0, eq)),
             parse_bound(spec.substr(eq + 1, colon - eq - 1), spec),
             parse_bound(spec.substr(colon + 1), spec)};
  validate({v});
  return v;
}

void validate(const std::vector<Variable>& variables) {
  if (variables.empty()) throw std::invalid_argument("no design variables given");
  std::set<std::string> seen;
  for (const auto& v : variables) {
    if (v.name.empty()) throw std::invalid_argument("a design variable has an empty name");
    if (!seen.insert(v.name).second)
      throw std::invalid_argument("design variable '" + v.name + "' is given twice");
    if (!std::isfinite(v.lower) || !std::isfinite(v.upper))
      throw std::invalid_argument("design variable '" + v.name + "': bounds must be finite");
    if (!(v.lower < v.upper))
      throw std::invalid_argument("design variable '" + v.name + "': lower bound " +
                                  std::to_string(v.lower) + " is not below upper bound " +
                                  std::to_string(v.upper));
  }
}

Eigen::MatrixXd to_physical(const Eigen::MatrixXd& unit_points, const std::vector<Variable>& variables) {
  if (unit_points.cols() != static_cast<Eigen::Index>(variables.size()))
    throw std::invalid_argument("design has " + std::to_string(unit_points.cols()) +
                                " columns but " + std::to_string(variables.size()) + " variables");
  Eigen::MatrixXd out(unit_points.rows(), unit_points.cols());
  for (Eigen::Index j = 0; j < out.cols(); ++j) {
    const auto& v = variables[static_cast<std::size_t>(j)];
    out.col(j) = (v.lower + (v.upper - v.lower) * unit_points.col(j).array()).matrix();
  }
  return out;
}

Eigen::MatrixXd to_unit(const Eigen::MatrixXd& physical_points, const std::vector<Variable>& variables) {
  if (physical_points.cols() != static_cast<Eigen::Index>(variables.size()))
    throw std::invalid_argument("design has " + std::to_string(physical_points.cols()) +
                                " columns but " + std::to_string(variables.size()) + " variables");
  Eigen::MatrixXd out(physical_points.rows(), physical_points.cols());
  for (Eigen::Index j = 0; j < out.cols(); ++j) {
    const auto& v = variables[static_cast<std::size_t>(j)];
    out.col(j) = ((physical_points.col(j).array() - v.lower) / (v.upper - v.lower)).matrix();
  }
  return out;
}

std::vector<std::string> names(const std::vector<Variable>& variables) {
  std::vector<std::string> out;
  out.reserve(variables.size());
  for (const auto& v : variables) out.push_back(v.name);
  return out;
}

}  // namespace prestretch::doe
