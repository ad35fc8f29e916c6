// prestretch study run|status|report: resumable DOE studies from a study file.
#include <iostream>

#include "cli/commands.hpp"
#include "study/report.hpp"
#include "study/runner.hpp"

namespace prestretch::cli {

void register_study(CLI::App& app) {
  auto* study = app.add_subcommand("study", "run a study file: DOE -> backend -> metamodel -> Sobol -> optimum -> verify");
  study->require_subcommand(1);

  struct RunArgs {
    std::string file;
    int jobs = 0;
    bool no_analysis = false, retry_failed = false, quiet = false, json = false;
  };
  auto run_args = std::make_shared<RunArgs>();
  auto* run = study->add_subcommand("run", "evaluate all pending points (resuming), then fit, optimize, verify, report");
  run->add_option("study", run_args->file, "the study file (TOML)")->required();
  run->add_option("-j,--jobs", run_args->jobs, "worker threads (default: run.jobs of the file, else the cores)")
      ->check(CLI::Range(0, 4096));
  run->add_flag("--no-analysis", run_args->no_analysis, "only evaluate the design; no fit, verification or report");
  run->add_flag("--retry-failed", run_args->retry_failed,
                "give points that failed with all their attempts used run.max_attempts more");
  run->add_flag("-q,--quiet", run_args->quiet, "no progress output");
  run->add_flag("--json", run_args->json, "print the run summary as JSON");
  run->callback([run_args]() {
    const auto def = study::load_study(run_args->file);
    study::RunOptions options;
    options.jobs = run_args->jobs;
    options.analysis = !run_args->no_analysis;
    options.retry_failed = run_args->retry_failed;
    options.progress = run_args->quiet ? 0 : -1;
    const auto summary = study::run_study(def, options);
    if (summary.worker) return;  // an MPI worker rank: rank 0 reports
    if (run_args->json) std::cout << summary.to_json().dump(2) << "\n";
    else std::cout << summary.report();
  });

  struct DirArgs {
    std::string dir;
    bool json = false;
  };
  auto status_args = std::make_shared<DirArgs>();
  auto* status = study->add_subcommand("status", "summarize a study's output dir (done, failed, pending, time per point)");
  status->add_option("dir", status_args->dir, "the study's output dir")->required();
  status->add_flag("--json", status_args->json, "print JSON");
  status->callback([status_args]() {
    const auto s = study::study_status(status_args->dir);
    if (status_args->json) std::cout << s.to_json().dump(2) << "\n";
    else std::cout << s.report();
  });

  auto report_args = std::make_shared<DirArgs>();
  auto* report = study->add_subcommand("report", "rebuild report.json, report.html, CSV tables and plots from the database");
  report->add_option("dir", report_args->dir, "the study's output dir")->required();
  report->callback([report_args]() {
    const auto r = study::rebuild_report(report_args->dir);
    for (const auto& w : r.warnings) std::cerr << "warning: " << w << "\n";
    std::cout << "wrote " << r.files.size() << " files in " << report_args->dir << "\n";
  });
}

}  // namespace prestretch::cli
