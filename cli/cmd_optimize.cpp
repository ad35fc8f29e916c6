// prestretch optimize: SLSQP calibration of backend responses toward target values.
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/backend_support.hpp"
#include "cli/commands.hpp"
#include "doe/table.hpp"
#include "optimizer/slsqp.hpp"

namespace prestretch::cli {
namespace {

struct OptimizeArgs {
  std::string backend;
  std::vector<std::string> targets, constraints, vars;
  int starts = 8;
  std::uint64_t seed = 1;
  double tolerance = 1e-3;
  int near_samples = -1;
  int max_evaluations = 1000;
  std::string out;
};

void run_optimize(const OptimizeArgs& a) {
  // Parse everything the user typed before any evaluation, so a typo costs nothing.
  std::vector<optimizer::Target> targets;
  for (const auto& t : a.targets) targets.push_back(optimizer::parse_target(t));
  std::vector<optimizer::Constraint> constraints;
  for (const auto& c : a.constraints) constraints.push_back(optimizer::parse_constraint(c));
  auto backend = fe_backend::make_backend(a.backend);
  const DrivenVariables dv = driven_variables(*backend, a.vars);
  const auto responses = backend_responses(*backend, dv);
  for (const auto& t : targets)
    if (std::find(responses.begin(), responses.end(), t.response) == responses.end())
      throw std::invalid_argument("--target " + t.response + "=...: backend '" + backend->name() +
                                  "' has no response '" + t.response + "' (responses: " + join_names(responses) + ")");
  for (const auto& c : constraints)
    if (std::find(responses.begin(), responses.end(), c.response) == responses.end())
      throw std::invalid_argument("--constraint on '" + c.response + "': backend '" + backend->name() +
                                  "' has no such response (responses: " + join_names(responses) + ")");
  const bool cheap = dynamic_cast<fe_backend::SurrogateBackend*>(backend.get()) ||
                     dynamic_cast<fe_backend::AnalyticBackend*>(backend.get());
  optimizer::OptimizeOptions o;
  o.starts = a.starts;
  o.seed = a.seed;
  o.tolerance = a.tolerance;
  o.max_evaluations = a.max_evaluations;
  o.near_optimal_samples = a.near_samples >= 0 ? a.near_samples : (cheap ? (1 << 16) : 0);
  const auto problem = make_problem(*backend, dv, responses);
  const auto s = optimizer::optimize(problem, targets, constraints, o);
  nlohmann::json j = s.to_json();
  j["backend"] = backend->name();
  j["seed"] = a.seed;
  j["fixed"] = dv.fixed;
  j["gradients"] = cheap ? "analytic" : "central finite differences";
  doe::write_file_atomic(a.out, j.dump(2) + "\n");
  std::cout << s.report() << "wrote " << a.out << "\n";
}

}  // namespace

void register_optimize(CLI::App& app) {
  auto args = std::make_shared<OptimizeArgs>();
  auto* sub = app.add_subcommand(
      "optimize", "Find the variables whose responses hit target values: minimise sum w |r - target| (paper eq. 13) "
                  "by multistart SLSQP, and describe the near-optimal set");
  sub->add_option("--backend", args->backend,
                  "Backend spec, usually model:FILE.json (a fitted metamodel, analytic gradients); also analytic:NAME "
                  "or batch:'...' (finite-difference gradients)")
      ->required();
  sub->add_option("--target", args->targets, "RESPONSE=VALUE[:WEIGHT], repeatable (e.g. y=0.519)")->required();
  sub->add_option("--constraint", args->constraints, "RESPONSE<=BOUND or RESPONSE>=BOUND, repeatable (e.g. 'y<=3')");
  sub->add_option("--var", args->vars,
                  "NAME=LO:HI: search box (default: the backend's variables; a subset holds the others at mid-range)")
      ->take_all();
  sub->add_option("--starts", args->starts, "Local SLSQP runs (half from the best sampled points, half space-filling)")
      ->default_val(8)
      ->check(CLI::PositiveNumber);
  sub->add_option("--seed", args->seed, "Seed of the candidate and near-optimal samples")->default_val(1);
  sub->add_option("--tolerance", args->tolerance, "Near-optimal threshold on the objective F")
      ->default_val(1e-3)
      ->check(CLI::PositiveNumber);
  sub->add_option("--near-samples", args->near_samples,
                  "Points sampled for the near-optimal set (default 65536 for model:/analytic:, 0 for programs)");
  sub->add_option("--max-evaluations", args->max_evaluations, "Model evaluations per local run")
      ->default_val(1000)
      ->check(CLI::PositiveNumber);
  sub->add_option("--out", args->out, "Output JSON (written atomically)")->required();
  sub->callback([args] { run_optimize(*args); });
}

}  // namespace prestretch::cli
