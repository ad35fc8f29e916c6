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

// Point and cell fields of one configuration: displacement; per tet the fibre direction, λ_C, λ_s,
// passive and active fibre stress S^ff, Green strain E (Voigt 11 22 33 12 23 13), J, region.
fe::VtuData fields(const fe::Assembler& as, const fe::State& state) {
  const fe::Mesh& mesh = as.problem().mesh;
  fe::VtuData d;
  fe::VtuArray u{"displacement", 3, {}, false};
  u.values.assign(state.displacement.data(), state.displacement.data() + state.displacement.size());
  d.point_data.push_back(u);
  fe::VtuArray fibre{"fibre", 3, {}, false}, lc{"lambda_C", 1, {}, false},
      ls{"lambda_s", 1, {}, false}, sp{"S_passive", 1, {}, false}, sa{"S_active", 1, {}, false},
      E{"green_strain", 6, {}, false}, J{"J", 1, {}, false}, region{"region", 1, {}, true};
  for (int e = 0; e < mesh.num_tets(); ++e) {
    Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
    for (int i = 0; i < 4; ++i) {
      const int a = mesh.tets[e][i];
      F += (mesh.nodes.col(a) + state.displacement.col(a)) * as.shape_gradients(e).row(i);
    }
    const Eigen::Matrix3d C = F.transpose() * F;
    const int r = mesh.tet_region[e];
    const fe::FibreLoad load = r < static_cast<int>(state.loads.fibre.size()) ? state.loads.fibre[r]
                                                                              : fe::FibreLoad{};
    const fe::FibreState fs = fe::fibre_state(as.tet_material(e), C, as.tet_fibre(e), load);
    const Eigen::Vector3d a0 = as.tet_fibre(e);
    fibre.values.insert(fibre.values.end(), {a0.x(), a0.y(), a0.z()});
    lc.values.push_back(fs.lambda_C);
    ls.values.push_back(fs.lambda_s);
    sp.values.push_back(fs.S_passive);
    sa.values.push_back(fs.S_active);
    const Eigen::Matrix3d G = 0.5 * (C - Eigen::Matrix3d::Identity());
    E.values.insert(E.values.end(), {G(0, 0), G(1, 1), G(2, 2), G(0, 1), G(1, 2), G(0, 2)});
    J.values.push_back(F.determinant());
    region.values.push_back(r);
  }
  for (auto* a : {&fibre, &lc, &ls, &sp, &sa, &E, &J, &region}) d.cell_data.push_back(std::move(*a));
  return d;
}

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
    fe::State reference;
    reference.displacement = Eigen::Matrix3Xd::Zero(3, file.problem.mesh.num_nodes());
    reference.loads.fibre.assign(file.problem.mesh.region_names.size(), fe::FibreLoad{});
    series->write(0.0, file.problem.mesh.nodes, file.problem.mesh.tets,
                  fields(*fields_assembler, reference));
    file.options.after_step = [&](const fe::State& state, int step) {
      series->write(step + 1.0, file.problem.mesh.nodes, file.problem.mesh.tets,
                    fields(*fields_assembler, state));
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
