// prestretch doe: write a design of experiments as CSV in physical units.
#include <cstdio>
#include <iostream>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "doe/design.hpp"
#include "doe/metrics.hpp"
#include "doe/sampling.hpp"
#include "doe/table.hpp"

namespace prestretch::cli {

namespace {

struct DoeArgs {
  std::string method = "maximin-lhs";
  int points = 0;
  bool points_given = false;
  std::vector<std::string> vars;
  std::uint64_t seed = 1;
  std::string out;
  std::string augment;
  bool metrics = false;
  bool verbose = false;
  double time_limit = 5.0;
  int levels = 0;
  double phi_p = 50.0;
  int iterations = 0;
  bool no_scramble = false;
  bool no_polish = false;
};

std::string join(const std::vector<std::string>& items) {
  std::string s;
  for (const auto& i : items) s += (s.empty() ? "" : ", ") + i;
  return s;
}

// Reads the design to augment: its columns must be exactly the --var names (any order) and
// every point must lie inside the bounds. Returns the points in --var order, physical units.
Eigen::MatrixXd read_existing(const std::string& path, const std::vector<doe::Variable>& variables) {
  const doe::Table table = doe::read_csv(path);
  const auto wanted = doe::names(variables);
  const std::set<std::string> want(wanted.begin(), wanted.end()), have(table.columns.begin(), table.columns.end());
  if (want != have)
    throw std::invalid_argument(path + ": columns (" + join(table.columns) + ") do not match the --var names (" +
                                join(wanted) + ")");
  Eigen::MatrixXd x = table.select(wanted);
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index k = 0; k < x.cols(); ++k) {
      const auto& v = variables[static_cast<std::size_t>(k)];
      if (x(i, k) < v.lower || x(i, k) > v.upper) {
        const int line = table.row_lines[static_cast<std::size_t>(i)];
        char buf[256];
        std::snprintf(buf, sizeof buf, ": %s = %.17g is outside the bounds [%.17g, %.17g]", v.name.c_str(), x(i, k),
                      v.lower, v.upper);
        throw std::invalid_argument(path + ":" + std::to_string(line) + buf);
      }
    }
  return x;
}

void run_doe(const DoeArgs& a) {
  doe::Options options;
  options.method = doe::parse_method(a.method);
  std::vector<doe::Variable> variables;
  for (const auto& spec : a.vars) variables.push_back(doe::parse_variable(spec));
  doe::validate(variables);
  const bool factorial_by_levels = options.method == doe::Method::full_factorial && a.levels > 0;
  if (!a.points_given && !factorial_by_levels)
    throw std::invalid_argument("--points is required (number of design points to generate)");
  if (a.points_given && a.points < 1)
    throw std::invalid_argument("--points must be at least 1 (got " + std::to_string(a.points) + ")");
  if (a.levels < 0) throw std::invalid_argument("--levels must be at least 1 (got " + std::to_string(a.levels) + ")");
  if (a.levels > 0 && options.method != doe::Method::full_factorial)
    throw std::invalid_argument("--levels applies to --method full-factorial only");
  if (!(a.time_limit > 0)) throw std::invalid_argument("--time-limit must be positive (seconds)");
  if (!(a.phi_p > 0)) throw std::invalid_argument("--phi-p must be positive");
  if (a.iterations < 0) throw std::invalid_argument("--iterations must be >= 0");
  options.points = a.points;
  options.seed = a.seed;
  options.time_limit_seconds = a.time_limit;
  options.levels = a.levels;
  options.phi_p_exponent = a.phi_p;
  options.max_iterations = a.iterations;
  options.scramble = !a.no_scramble;
  options.maximin_polish = !a.no_polish;

  // Metrics cost O(n^2 d): computed only when asked for.
  doe::Summary summary;
  doe::Summary* want_summary = a.metrics || a.verbose ? &summary : nullptr;
  Eigen::MatrixXd physical;
  if (!a.augment.empty()) {
    const Eigen::MatrixXd existing = read_existing(a.augment, variables);
    const Eigen::MatrixXd unit = doe::augment(doe::to_unit(existing, variables), options, want_summary);
    physical = doe::to_physical(unit, variables);
    // The given points are written back exactly as read, not through the unit-cube round trip.
    physical.topRows(existing.rows()) = existing;
  } else {
    physical = doe::to_physical(doe::generate(static_cast<int>(variables.size()), options, want_summary), variables);
  }
  doe::write_csv(a.out, doe::Table{doe::names(variables), physical});
  if (a.verbose) std::cerr << summary.report() << "wrote " << a.out << " (" << physical.rows() << " points)\n";
  if (a.metrics) {
    nlohmann::json j;
    j["min_distance"] = summary.metrics.min_distance;
    j["phi_p"] = summary.metrics.phi_p;
    j["cd2"] = summary.metrics.cd2;
    std::cout << j.dump() << std::endl;
  }
}

}  // namespace

void register_doe(CLI::App& app) {
  auto args = std::make_shared<DoeArgs>();
  auto* sub = app.add_subcommand(
      "doe",
      "Design of experiments: write a space-filling design as CSV (header = variable names, one row per\n"
      "point, physical units). Example:\n"
      "  prestretch doe --method maximin-lhs --points 150 --var an=0.05:0.45 --var bi=0.05:0.45 --out design.csv");
  sub->add_option("--method", args->method,
                  "maximin-lhs: Latin hypercube optimized for the Morris-Mitchell phi_p criterion by the enhanced\n"
                  "  stochastic evolutionary algorithm (Jin, Chen & Sudjianto 2005), then a maximin phase;\n"
                  "lhs: random Latin hypercube; sobol: scrambled Sobol' (Joe-Kuo direction numbers);\n"
                  "halton: scrambled Halton; full-factorial: every combination of --levels levels")
      ->capture_default_str();
  sub->add_option("--points", args->points,
                  "Number of design points (with --augment: number of new points). full-factorial: L^d, or give --levels");
  sub->add_option("--var", args->vars, "Design variable name=lower:upper, e.g. bi=0.05:0.45; repeat for each variable")
      ->required();
  sub->add_option("--seed", args->seed, "Seed of the random generator (same seed, same design)")->capture_default_str();
  sub->add_option("--out", args->out, "Output CSV file (written atomically)")->required();
  sub->add_option("--augment", args->augment,
                  "CSV of existing points to keep (columns = the --var names, points inside the bounds); --points new\n"
                  "points are added around them (maximin-lhs: optimized; lhs: random LHS)");
  sub->add_flag("--metrics", args->metrics,
                "Print {\"min_distance\", \"phi_p\", \"cd2\"} of the design mapped to the unit cube as JSON on stdout");
  sub->add_option("--time-limit", args->time_limit,
                  "Wall-clock limit of the maximin-lhs optimization in seconds (the design is reproducible only\n"
                  "if the iteration budget ends first)")
      ->capture_default_str();
  sub->add_option("--levels", args->levels, "full-factorial: levels per variable, at the bounds and evenly between");
  sub->add_option("--phi-p", args->phi_p, "Exponent p of the phi_p criterion (maximin-lhs, --metrics)")->capture_default_str();
  sub->add_option("--iterations", args->iterations,
                  "maximin-lhs: outer ESE iterations (0 = automatic budget, about 2 s for 150 x 5)")
      ->capture_default_str();
  sub->add_flag("--no-scramble", args->no_scramble, "sobol, halton: the plain (unscrambled) sequence");
  sub->add_flag("--no-polish", args->no_polish, "maximin-lhs: skip the final maximin phase");
  sub->add_flag("-v,--verbose", args->verbose, "Print the optimization summary on stderr");
  sub->callback([args, sub] {
    args->points_given = sub->count("--points") > 0;
    run_doe(*args);
  });
}

}  // namespace prestretch::cli
