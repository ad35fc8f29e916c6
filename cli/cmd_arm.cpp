// prestretch arm mesh --mesh LEVEL --out DIR
// prestretch arm run --prestretch an=..,bi=..,ba=..,br=..,tr=.. [--mesh LEVEL | --msh FILE]
//                    [--vtu DIR] --out result.json
// prestretch arm scenarios --prestretch ... --sequence table7|FILE [--mesh LEVEL] --out result.json
// All input (pre-stretches, mesh level, user mesh groups, scenario file) is checked before any
// solve; outputs are written atomically.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>

#include "cli/commands.hpp"
#include "doe/table.hpp"
#include "fe_backend/arm/arm_backend.hpp"
#include "fe_backend/arm/arm_files.hpp"
#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/protocol.hpp"
#include "fe_backend/arm/scenarios.hpp"
#include "fe_backend/fe/vtu.hpp"

namespace prestretch::cli {
namespace {

struct ArmArgs {
  std::string mesh = "coarse", msh, out, vtu, prestretch, sequence = "table7", options;
  double rtol = 0.0, atol = 0.0;
  bool quiet = false, verbose = false;
};

// The backend's option string (the keys a study file's `spec` takes), parsed once, with the mesh
// from --mesh or --msh.
arm::ArmBackendOptions backend_options(const ArmArgs& a) {
  arm::ArmBackendOptions o = arm::parse_arm_backend_options(a.options);
  if (o.level != arm::MeshLevel::coarse || !o.mesh_file.empty())
    throw std::invalid_argument("--options '" + a.options + "': give the mesh with --mesh or --msh");
  if (!a.msh.empty()) {
    if (o.exact_sections)
      throw std::invalid_argument("--options exact-sections applies to the built-in meshes, not to --msh " + a.msh);
    o.mesh_file = a.msh;
  } else {
    o.level = arm::parse_mesh_level(a.mesh);   // throws listing coarse|medium|fine
  }
  return o;
}

// The protocol options of `parsed`, then the flags.
arm::ProtocolOptions protocol_options(const ArmArgs& a, const arm::ArmBackendOptions& parsed) {
  arm::ProtocolOptions o = parsed.protocol;
  if (a.rtol > 0.0) o.solver.residual_tolerance = a.rtol;
  if (a.atol > 0.0) o.solver.absolute_residual_tolerance = a.atol;
  o.solver.verbose = a.verbose;   // one line per increment on stderr
  if (!a.quiet)
    o.after_step = [](const arm::StepRecord& r) {
      std::fprintf(stderr, "%s: %s, theta %.2f deg, %d Newton iterations, %.1f s\n", r.name.c_str(),
                   r.converged ? "converged" : "FAILED", r.theta_deg, r.newton_iterations,
                   r.wall_seconds);
    };
  return o;
}

void run_mesh(const ArmArgs& a) {
  if (a.out.empty()) throw std::invalid_argument("arm mesh: --out DIR is required");
  const arm::ArmModel model = arm::load_arm(backend_options(a));
  arm::write_arm_files(model, a.out);   // VTU, bones, .msh, tet counts, model JSON
  std::cout << arm::tet_count_table(model) << "wrote " << a.out << "\n";
}

void run_arm(const ArmArgs& a) {
  if (a.out.empty()) throw std::invalid_argument("arm run: --out result.json is required");
  if (a.prestretch.empty()) throw std::invalid_argument("arm run: --prestretch an=..,bi=..,ba=..,br=..,tr=.. is required");
  const arm::Prestretch pre = arm::parse_prestretch(a.prestretch);
  const arm::ArmBackendOptions parsed = backend_options(a);
  const arm::ArmModel model = arm::load_arm(parsed);
  const arm::ProtocolOptions options = protocol_options(a, parsed);
  arm::validate_prestretch(model, pre, options);   // before any solve
  if (!a.vtu.empty()) std::filesystem::create_directories(a.vtu);
  const arm::ProtocolSummary s = arm::run_protocol(model, pre, options, a.vtu);
  doe::write_file_atomic(a.out, s.to_json().dump(2) + "\n");
  if (!a.quiet) std::cout << s.report();
  if (!s.converged) throw std::runtime_error("arm run: " + s.failed_step + " did not converge (see " + a.out + ")");
}

void run_scenarios(const ArmArgs& a) {
  if (a.out.empty()) throw std::invalid_argument("arm scenarios: --out result.json is required");
  if (a.prestretch.empty()) throw std::invalid_argument("arm scenarios: --prestretch is required");
  const arm::Prestretch pre = arm::parse_prestretch(a.prestretch);
  const std::vector<arm::ActivationScenario> seq =
      a.sequence == "table7" ? arm::table7_scenarios() : arm::read_scenarios(a.sequence);
  const arm::ArmBackendOptions parsed = backend_options(a);
  const arm::ArmModel model = arm::load_arm(parsed);
  const arm::ProtocolOptions options = protocol_options(a, parsed);
  arm::validate_prestretch(model, pre, options);
  const arm::ScenarioSummary s = arm::run_scenarios(model, pre, seq, options);
  doe::write_file_atomic(a.out, s.to_json().dump(2) + "\n");
  if (!a.quiet) std::cout << s.report();
  if (!s.converged) throw std::runtime_error("arm scenarios: " + s.message);
}

}  // namespace

void register_arm(CLI::App& app) {
  auto* arm = app.add_subcommand("arm", "the embedded FE elbow model");
  arm->require_subcommand(1);
  auto args = std::make_shared<ArmArgs>();
  auto common = [&](CLI::App* c) {
    c->add_option("--mesh", args->mesh, "mesh level: coarse|medium|fine")->capture_default_str();
    c->add_option("--msh", args->msh, "a user's Gmsh .msh with the arm's physical groups");
    c->add_option("--out", args->out, "output file or directory")->required();
    c->add_flag("--quiet", args->quiet, "no table on stdout, no progress on stderr");
    c->add_flag("--verbose", args->verbose, "one line per load increment on stderr");
  };
  auto solver_options = [&](CLI::App* c) {
    c->add_option("--options", args->options,
                  "protocol options as in a study's arm spec: pieces=N, increments=N, gravity_increments=N, contact_k=, muscle_contact_k=, "
                  "contact_smoothing=, max_hinge_step_deg=, max_turn_deg=, energy_ls=, stall_acceptance=, pt_decay=, crawl=, volumes=nodal|patch, "
                  "fibre-frame=mesh|unstretched, no-contact, no-bands, no-muscle-contact, slave-contact-tangent, regularized-pivots, uniform-shift, follow_mm=, ls5-path, no-predictor, quadratic, retry-from-last, exact-sections");
    c->add_option("--rtol", args->rtol, "Newton relative residual tolerance (default 0: absolute test only)")
        ->check(CLI::NonNegativeNumber);
    c->add_option("--atol", args->atol, "Newton absolute residual tolerance, N (default 0.02)")
        ->check(CLI::Range(1e-9, 1e3));
  };
  auto* mesh = arm->add_subcommand("mesh", "write the arm model (VTU) and its tet counts");
  common(mesh);
  mesh->callback([args] { run_mesh(*args); });
  auto* run = arm->add_subcommand("run", "one design point: LS-1 ... LS-7");
  common(run);
  run->add_option("--prestretch", args->prestretch, "an=..,bi=..,ba=..,br=..,tr=.. in [0.05, 0.45]")->required();
  solver_options(run);
  run->add_option("--vtu", args->vtu, "directory for a VTU/PVD series (one file per load step)");
  run->callback([args] { run_arm(*args); });
  auto* sc = arm->add_subcommand("scenarios", "activation scenarios after LS-1 ... LS-3 (paper Table 7)");
  common(sc);
  sc->add_option("--prestretch", args->prestretch, "an=..,bi=..,ba=..,br=..,tr=..")->required();
  solver_options(sc);
  sc->add_option("--sequence", args->sequence, "table7 or a CSV file (header: muscle keys)")->capture_default_str();
  sc->callback([args] { run_scenarios(*args); });
}

}  // namespace prestretch::cli
