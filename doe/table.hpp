#pragma once
// Design and sample tables as CSV: a header of column names, then one row of numbers per point.
// Reading reports the file, line and column of anything malformed; writing is atomic
// (a temporary file renamed into place), so a failed run leaves no partial output behind.
#include <Eigen/Dense>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace prestretch::doe {

struct Table {
  std::vector<std::string> columns;
  Eigen::MatrixXd values;  // rows x columns.size()
  std::vector<int> row_lines = {};  // 1-based source line of each row (filled by read_csv), may be empty

  // Index of the named column; throws std::invalid_argument listing the columns there are.
  Eigen::Index column(std::string_view name) const;
  bool has_column(std::string_view name) const;
  // The named columns, in the given order, as an n x names.size() matrix.
  Eigen::MatrixXd select(const std::vector<std::string>& names) const;
};

// Throws std::runtime_error "FILE:LINE: ..." for an unreadable or empty file, a ragged row,
// a field that is not a finite number, a duplicate or empty column name.
Table read_csv(const std::filesystem::path& path);

// Full precision (17 significant digits), atomic replace.
void write_csv(const std::filesystem::path& path, const Table& table);

// Writes text to path atomically (temporary file in the same folder, then rename).
void write_file_atomic(const std::filesystem::path& path, std::string_view text);

}  // namespace prestretch::doe
