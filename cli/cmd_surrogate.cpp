// prestretch fit / predict: fit a multiquadric RBF metamodel to a CSV of samples, evaluate it.
#include <cmath>
#include <iostream>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "doe/design.hpp"
#include "doe/table.hpp"
#include "surrogate/rbf.hpp"

namespace prestretch::cli {

namespace {

std::string join(const std::vector<std::string>& items) {
  std::string s;
  for (const auto& i : items) s += (s.empty() ? "" : ", ") + i;
  return s;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const auto comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (item.empty()) throw std::invalid_argument("--inputs '" + text + "': empty name in the list");
    out.push_back(item);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

int line_of(const doe::Table& table, Eigen::Index row) {
  return row < static_cast<Eigen::Index>(table.row_lines.size()) ? table.row_lines[static_cast<std::size_t>(row)]
                                                                  : static_cast<int>(row + 2);
}

struct FitArgs {
  std::string samples;
  std::string response;
  std::string inputs;
  std::vector<std::string> bounds;
  bool anisotropic = false;
  std::string smoothing = "off";
  std::string criterion = "loo";
  double shape = 0.0;
  double max_rounding = 1e-10;
  std::string out;
  bool verbose = false;
};

void run_fit(const FitArgs& a, bool shape_given) {
  const doe::Table table = doe::read_csv(a.samples);
  if (!table.has_column(a.response))
    throw std::invalid_argument(a.samples + ": no column '" + a.response + "' for --response (columns: " +
                                join(table.columns) + ")");
  std::vector<std::string> inputs;
  if (a.inputs.empty()) {
    for (const auto& c : table.columns)
      if (c != a.response) inputs.push_back(c);
    if (inputs.empty()) throw std::invalid_argument(a.samples + ": no input columns besides the response '" + a.response + "'");
  } else {
    inputs = split_list(a.inputs);
    std::set<std::string> seen;
    for (const auto& name : inputs) {
      if (!seen.insert(name).second) throw std::invalid_argument("--inputs: '" + name + "' is listed twice");
      if (name == a.response) throw std::invalid_argument("--inputs: '" + name + "' is the response");
      if (!table.has_column(name))
        throw std::invalid_argument(a.samples + ": no column '" + name + "' for --inputs (columns: " +
                                    join(table.columns) + ")");
    }
  }
  const Eigen::MatrixXd X = table.select(inputs);
  const Eigen::VectorXd y = table.values.col(table.column(a.response));

  // Bounds: given ones, else the data's range (a constant input cannot be fitted: say which).
  std::vector<doe::Variable> variables;
  for (std::size_t j = 0; j < inputs.size(); ++j) {
    const Eigen::Index col = static_cast<Eigen::Index>(j);
    variables.push_back({inputs[j], X.col(col).minCoeff(), X.col(col).maxCoeff()});
  }
  std::set<std::string> bounded;
  for (const auto& spec : a.bounds) {
    const doe::Variable v = doe::parse_variable(spec);
    bool found = false;
    for (auto& var : variables)
      if (var.name == v.name) {
        var = v;
        found = true;
      }
    if (!found) throw std::invalid_argument("--bounds " + spec + ": '" + v.name + "' is not an input (inputs: " + join(inputs) + ")");
    if (!bounded.insert(v.name).second) throw std::invalid_argument("--bounds: '" + v.name + "' is given twice");
  }
  for (std::size_t j = 0; j < variables.size(); ++j) {
    const Eigen::Index col = static_cast<Eigen::Index>(j);
    if (X.col(col).minCoeff() == X.col(col).maxCoeff())
      throw std::invalid_argument(a.samples + ": input '" + inputs[j] + "' has the same value (" +
                                  std::to_string(X(0, col)) + ") in every row: leave it out of --inputs");
  }

  surrogate::RbfOptions options;
  options.anisotropic = a.anisotropic;
  if (shape_given) options.shape = a.shape;
  if (!(a.max_rounding > 0.0 && a.max_rounding < 1.0))
    throw std::invalid_argument("--max-rounding must be in (0, 1), got " + std::to_string(a.max_rounding));
  options.max_rounding = a.max_rounding;
  if (a.smoothing == "off") {
    options.smoothing = surrogate::Smoothing::off;
  } else if (a.smoothing == "auto") {
    options.smoothing = surrogate::Smoothing::automatic;
  } else {
    std::size_t used = 0;
    double value = -1.0;
    try {
      value = std::stod(a.smoothing, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != a.smoothing.size() || !std::isfinite(value) || value < 0.0)
      throw std::invalid_argument("--smoothing '" + a.smoothing + "': expected auto, off or a non-negative number");
    options.smoothing = surrogate::Smoothing::fixed;
    options.ridge = value;
  }
  if (a.criterion == "loo") options.criterion = surrogate::Criterion::loo;
  else if (a.criterion == "gcv") options.criterion = surrogate::Criterion::gcv;
  else throw std::invalid_argument("--criterion '" + a.criterion + "': expected loo or gcv");

  for (std::size_t j = 0; j < variables.size(); ++j) doe::validate({variables[j]});
  if (const auto dup = surrogate::find_duplicate(X, variables, options.duplicate_tolerance))
    throw std::invalid_argument(a.samples + ": lines " + std::to_string(line_of(table, dup->first)) + " and " +
                                std::to_string(line_of(table, dup->second)) +
                                " are the same point: an interpolating RBF needs distinct points; remove or average them");

  surrogate::AccuracyReport report;
  surrogate::RbfModel model;
  try {
    model = surrogate::fit_rbf(X, y, variables, a.response, options, &report);
  } catch (const std::exception& e) {
    throw std::runtime_error(a.samples + ": " + e.what());
  }
  model.save(a.out);
  for (const auto& w : report.warnings) std::cerr << "prestretch fit: warning: " << w << "\n";
  if (a.verbose) std::cerr << report.report() << "wrote " << a.out << "\n";
  nlohmann::json j = report.to_json();
  j["response"] = a.response;
  j["inputs"] = inputs;
  j["model"] = a.out;
  std::cout << j.dump(2) << std::endl;
}

struct PredictArgs {
  std::string model;
  std::string points;
  std::string out;
  bool gradient = false;
};

void run_predict(const PredictArgs& a) {
  const surrogate::RbfModel model = surrogate::RbfModel::load(a.model);
  const doe::Table table = doe::read_csv(a.points);
  const auto names = doe::names(model.variables());
  std::vector<std::string> missing;
  for (const auto& n : names)
    if (!table.has_column(n)) missing.push_back(n);
  if (!missing.empty())
    throw std::invalid_argument(a.points + ": missing input column" + (missing.size() > 1 ? "s " : " ") +
                                join(missing) + " (the model " + a.model + " has inputs " + join(names) + ")");
  const Eigen::MatrixXd X = table.select(names);
  const Eigen::Index n = X.rows(), d = X.cols();

  doe::Table out;
  out.columns = names;
  out.columns.push_back(model.response());
  if (a.gradient)
    for (const auto& v : names) out.columns.push_back("d" + model.response() + "/d" + v);
  out.values.resize(n, static_cast<Eigen::Index>(out.columns.size()));
  out.values.leftCols(d) = X;
  out.values.col(d) = model.predict(X);
  if (a.gradient)
    for (Eigen::Index i = 0; i < n; ++i) out.values.row(i).segment(d + 1, d) = model.gradient(X.row(i).transpose()).transpose();

  Eigen::Index outside = 0;
  int first_line = 0;
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < d; ++j) {
      const auto& v = model.variables()[static_cast<std::size_t>(j)];
      if (X(i, j) < v.lower || X(i, j) > v.upper) {
        if (outside++ == 0) first_line = line_of(table, i);
        break;
      }
    }
  doe::write_csv(a.out, out);
  if (outside > 0)
    std::cerr << "prestretch predict: warning: " << outside << " of " << n << " points (first at " << a.points << ":"
              << first_line << ") lie outside the model's bounds: extrapolated\n";
}

}  // namespace

void register_surrogate(CLI::App& app) {
  auto fit = std::make_shared<FitArgs>();
  auto* f = app.add_subcommand(
      "fit",
      "Fit a Hardy multiquadric RBF metamodel (linear tail, inputs scaled to [0,1] by their bounds, shape\n"
      "chosen by Rippa's closed-form leave-one-out error) to a CSV of samples; print the accuracy report as\n"
      "JSON. Example:\n"
      "  prestretch fit samples.csv --response r --anisotropic --out model.json");
  f->add_option("samples", fit->samples, "CSV of samples: a header, one row per point (inputs and the response)")
      ->required();
  f->add_option("--response", fit->response, "Column to fit")->required();
  f->add_option("--inputs", fit->inputs, "Comma-separated input columns (default: every column but the response)");
  f->add_option("--bounds", fit->bounds,
                "Input bounds name=lower:upper used to scale it to [0,1] (default: the data's min:max); repeatable");
  f->add_flag("--anisotropic", fit->anisotropic, "Also tune one length scale per input by leave-one-out");
  f->add_option("--smoothing", fit->smoothing,
                "off: interpolate; auto: ridge chosen with the shape by the --criterion; VALUE: fixed ridge\n"
                "lambda >= 0 (kernel units, independent of the response's scale) for noisy responses")
      ->capture_default_str();
  f->add_option("--criterion", fit->criterion, "loo (Rippa's leave-one-out) or gcv (generalised cross-validation)")
      ->capture_default_str();
  f->add_option("--shape", fit->shape, "Fix the shape parameter c (unit-cube units) instead of tuning it");
  f->add_option("--max-rounding", fit->max_rounding,
                "Tuning keeps the rounding error of predictions below this (normalised-output units, i.e.\n"
                "times the response's std). Larger values let the shape approach the flat limit: more accurate\n"
                "on smooth responses (Friedman #1: R2 0.99995 -> 0.999998 at 1e-6), noisier gradients")
      ->capture_default_str();
  f->add_option("--out", fit->out, "Model file to write (JSON, atomic)")->required();
  f->add_flag("-v,--verbose", fit->verbose, "Print a readable report on stderr");
  f->callback([fit, f] { run_fit(*fit, f->count("--shape") > 0); });

  auto pred = std::make_shared<PredictArgs>();
  auto* p = app.add_subcommand(
      "predict",
      "Evaluate a fitted RBF model at the points of a CSV; write the input columns, the prediction (column\n"
      "named after the response) and with --gradient one column d<response>/d<input> per input. Example:\n"
      "  prestretch predict model.json points.csv --gradient --out pred.csv");
  p->add_option("model", pred->model, "Model file written by prestretch fit")->required();
  p->add_option("points", pred->points, "CSV with (at least) the model's input columns")->required();
  p->add_option("--out", pred->out, "Output CSV (written atomically)")->required();
  p->add_flag("--gradient", pred->gradient, "Add the analytic partial derivatives, physical units");
  p->callback([pred] { run_predict(*pred); });
}

}  // namespace prestretch::cli
