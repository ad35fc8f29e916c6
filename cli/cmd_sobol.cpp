// prestretch sobol: first-order and total Sobol indices of one response of a backend.
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/backend_support.hpp"
#include "cli/commands.hpp"
#include "doe/table.hpp"
#include "sensitivity/sobol.hpp"

namespace prestretch::cli {
namespace {

struct SobolArgs {
  std::string backend;
  int samples = 0;
  std::uint64_t seed = 1;
  int bootstrap = 0;
  double confidence = 0.95;
  bool second_order = false;
  std::vector<std::string> vars;
  std::string response;
  std::string out;
};

void run_sobol(const SobolArgs& a) {
  auto backend = fe_backend::make_backend(a.backend);
  const DrivenVariables dv = driven_variables(*backend, a.vars);
  const auto available = backend_responses(*backend, dv);
  std::string response = a.response;
  if (response.empty()) {
    if (available.size() != 1)
      throw std::invalid_argument("backend '" + backend->name() + "' has " + std::to_string(available.size()) +
                                  " responses: choose one with --response (" + join_names(available) + ")");
    response = available.front();
  } else if (std::find(available.begin(), available.end(), response) == available.end()) {
    throw std::invalid_argument("--response " + response + ": backend '" + backend->name() +
                                "' has no such response (responses: " + join_names(available) + ")");
  }
  sensitivity::SobolOptions o;
  o.evaluations = a.samples;
  o.seed = a.seed;
  o.bootstrap = a.bootstrap;
  o.confidence = a.confidence;
  o.second_order = a.second_order;
  auto f = [&](const Eigen::MatrixXd& unit) {
    const Eigen::MatrixXd X = doe::to_physical(unit, dv.active);
    return Eigen::VectorXd(evaluate_points(*backend, dv, X, {response}).col(0));
  };
  const auto r = sensitivity::sobol_indices(f, doe::names(dv.active), o);
  nlohmann::json j = r.to_json();
  j["backend"] = backend->name();
  j["response"] = response;
  j["seed"] = a.seed;
  auto vars = nlohmann::json::array();
  for (const auto& v : dv.active) vars.push_back({{"name", v.name}, {"lower", v.lower}, {"upper", v.upper}});
  j["variables"] = vars;
  j["fixed"] = dv.fixed;
  doe::write_file_atomic(a.out, j.dump(2) + "\n");
  std::cout << "response " << response << " of " << backend->name() << "\n" << r.report() << "wrote " << a.out << "\n";
}

}  // namespace

void register_sobol(CLI::App& app) {
  auto args = std::make_shared<SobolArgs>();
  auto* sub = app.add_subcommand("sobol", "First-order and total Sobol indices of a backend response "
                                          "(Saltelli 2010 design, Janon / Jansen estimators, bootstrap intervals)");
  sub->add_option("--backend", args->backend,
                  "Backend spec: analytic:ishigami | analytic:sobol-g:a=0,1,4.5 | analytic:friedman | "
                  "model:FILE.json | batch:'PROGRAM ARGS {in} {out}' | batch:sh:'SCRIPT'")
      ->required();
  sub->add_option("--samples", args->samples,
                  "Total number of evaluations N; the base sample is N/(d+2) rounded down to a power of two "
                  "(the JSON reports the evaluations used)")
      ->required();
  sub->add_option("--seed", args->seed, "Seed of the scrambled Sobol' sample and of the bootstrap")->default_val(1);
  sub->add_option("--bootstrap", args->bootstrap, "Bootstrap resamples for the confidence intervals (0: none)")
      ->default_val(0)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--confidence", args->confidence, "Confidence level of the intervals")->default_val(0.95);
  sub->add_flag("--second-order", args->second_order, "Also second-order indices (N/(2d+2) base samples)");
  sub->add_option("--var", args->vars,
                  "NAME=LO:HI; default: the backend's own variables. For a backend with variables, a subset "
                  "(the others are held at mid-range); required for external programs")
      ->take_all();
  sub->add_option("--response", args->response, "Response to analyse (default: the backend's only response)");
  sub->add_option("--out", args->out, "Output JSON (written atomically)")->required();
  sub->callback([args] { run_sobol(*args); });
}

}  // namespace prestretch::cli
