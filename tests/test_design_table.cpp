#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "doe/design.hpp"
#include "doe/table.hpp"

using namespace prestretch::doe;

namespace {
std::filesystem::path temp_file(const std::string& name, const std::string& text) {
  auto p = std::filesystem::temp_directory_path() / ("prestretch_test_" + name);
  std::ofstream(p) << text;
  return p;
}
}  // namespace

TEST(Design, ParseVariable) {
  const auto v = parse_variable("bi=0.05:0.45");
  EXPECT_EQ(v.name, "bi");
  EXPECT_DOUBLE_EQ(v.lower, 0.05);
  EXPECT_DOUBLE_EQ(v.upper, 0.45);
  EXPECT_THROW(parse_variable("bi=0.45:0.05"), std::invalid_argument);
  EXPECT_THROW(parse_variable("bi=0.1"), std::invalid_argument);
  EXPECT_THROW(parse_variable("bi=a:1"), std::invalid_argument);
  EXPECT_THROW(validate({{"a", 0, 1}, {"a", 0, 2}}), std::invalid_argument);
}

TEST(Design, UnitPhysicalRoundTrip) {
  const std::vector<Variable> vars{{"a", -1.0, 3.0}, {"b", 0.05, 0.45}};
  Eigen::MatrixXd u(2, 2);
  u << 0.0, 1.0, 0.25, 0.5;
  const auto x = to_physical(u, vars);
  EXPECT_DOUBLE_EQ(x(0, 0), -1.0);
  EXPECT_DOUBLE_EQ(x(0, 1), 0.45);
  EXPECT_DOUBLE_EQ(x(1, 0), 0.0);
  EXPECT_NEAR(x(1, 1), 0.25, 1e-15);
  EXPECT_LT((to_unit(x, vars) - u).norm(), 1e-14);
}

TEST(Table, RoundTripFullPrecision) {
  Table t{{"x", "y"}, Eigen::MatrixXd(2, 2)};
  t.values << 0.1, 1.0 / 3.0, -2.5e-12, 7.0;
  const auto p = std::filesystem::temp_directory_path() / "prestretch_test_roundtrip.csv";
  write_csv(p, t);
  const auto back = read_csv(p);
  EXPECT_EQ(back.columns, t.columns);
  EXPECT_EQ(back.values, t.values);  // 17 digits: bit-exact
  EXPECT_EQ(back.column("y"), 1);
  EXPECT_THROW(back.column("z"), std::invalid_argument);
}

TEST(Table, ErrorsNameFileAndLine) {
  auto expect_message = [](const std::string& text, const std::string& fragment) {
    const auto p = temp_file("bad.csv", text);
    try {
      read_csv(p);
      FAIL() << "no error for: " << text;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  expect_message("", "empty file");
  expect_message("a,b\n", "no data rows");
  expect_message("a,b\n1,2\n3\n", "bad.csv:3: 1 fields");
  expect_message("a,b\n1,nan\n", "bad.csv:2: column 'b': 'nan'");
  expect_message("a,b\n1,x\n", "bad.csv:2: column 'b'");
  expect_message("a,a\n1,2\n", "appears twice");
  EXPECT_THROW(read_csv("/nonexistent/file.csv"), std::runtime_error);
}
