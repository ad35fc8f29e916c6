// prestretch fe run problem.toml [--vtu DIR] --out summary.json
// Solves a quasi-static FE problem file and writes the per-step JSON summary (and, with --vtu, a
// VTU file per converged step plus a PVD series for ParaView).
#include <filesystem>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "cli/commands.hpp"
#include "doe/table.hpp"
#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/output_fields.hpp"
#include "fe_backend/fe/problem_file.hpp"
#include "fe_backend/fe/solver.hpp"
#include "fe_backend/fe/vtu.hpp"

namespace prestretch::cli {
namespace {

struct FeRunArgs {
  std::string problem;
  std::string vtu;
  std::string out;
  bool quiet = false;
};

void run_fe(const FeRunArgs& a) {
  fe::ProblemFile file = fe::read_problem_file(a.problem);
  if (a.out.empty()) throw std::invalid_argument("fe run: --out summary.json is required");
  std::unique_ptr<fe::Assembler> fields_assembler;
  std::unique_ptr<fe::VtuSeries> series;
  if (!a.vtu.empty()) {
    std::filesystem::create_directories(a.vtu);
    series = std::make_unique<fe::VtuSeries>(a.vtu, "step");
    fields_assembler = std::make_unique<fe::Assembler>(file.problem);
    // Step 0: the reference configuration.
    const fe::State reference = fe::reference_state(file.problem.mesh);
    series->write(0.0, file.problem.mesh.nodes, file.problem.mesh.tets,
                  fe::solution_fields(*fields_assembler, reference));
    file.options.after_step = [&](const fe::State& state, int step) {
      series->write(step + 1.0, file.problem.mesh.nodes, file.problem.mesh.tets,
                    fe::solution_fields(*fields_assembler, state));
    };
  }
  const fe::SolveSummary summary = fe::solve(file.problem, file.options);
  nlohmann::json j = summary.to_json();
  j["problem"] = a.problem;
  j["volume_averaging"] = fe::to_string(file.problem.volume_averaging);
  if (series) j["pvd"] = series->pvd_path().string();
  doe::write_file_atomic(a.out, j.dump(2) + "\n");
  if (!a.quiet) std::cout << summary.report();
  if (!summary.converged)
    throw std::runtime_error("fe run: the solve did not converge (" + summary.message +
                             "); summary written to " + a.out);
}

}  // namespace

void register_fe(CLI::App& app) {
  CLI::App* fe = app.add_subcommand("fe", "Embedded finite-element solver");
  fe->require_subcommand(1);
  auto args = std::make_shared<FeRunArgs>();
  CLI::App* run = fe->add_subcommand("run", "Solve a quasi-static problem file (TOML)");
  run->add_option("problem", args->problem, "Problem file (.toml)")->required();
  run->add_option("--vtu", args->vtu, "Directory for VTU files (one per converged step) and a PVD");
  run->add_option("--out", args->out, "JSON summary (per step)")->required();
  run->add_flag("--quiet", args->quiet, "Do not print the summary table");
  run->callback([args] { run_fe(*args); });
}

}  // namespace prestretch::cli
