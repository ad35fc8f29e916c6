#pragma once
// Design variables and the mapping between physical units and the unit cube.
// A design is an n x d matrix, one point per row, columns in the order of its variables.
#include <Eigen/Dense>
#include <string>
#include <string_view>
#include <vector>

namespace prestretch::doe {

struct Variable {
  std::string name;
  double lower = 0.0;
  double upper = 1.0;
};

// Parses "name=lower:upper" (e.g. "bi=0.05:0.45"). Throws std::invalid_argument naming the spec.
Variable parse_variable(std::string_view spec);

// Throws std::invalid_argument when a name is empty or repeated, a bound is not finite or lower >= upper.
void validate(const std::vector<Variable>& variables);

Eigen::MatrixXd to_physical(const Eigen::MatrixXd& unit_points, const std::vector<Variable>& variables);
Eigen::MatrixXd to_unit(const Eigen::MatrixXd& physical_points, const std::vector<Variable>& variables);

std::vector<std::string> names(const std::vector<Variable>& variables);

}  // namespace prestretch::doe
