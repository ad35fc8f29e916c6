// What the study machinery costs per design point, apart from the model itself:
//   - committing a finished point to the SQLite store (WAL, one transaction per point);
//   - the command backend's per-point overhead (work dir, template, fork/exec, output parsing)
//     with a trivial solver (/bin/sh printing the response);
//   - a whole study of an instantaneous analytic function (design, evaluations, fit, Sobol,
//     optimization, verification, report) with 1 and 2 worker threads.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "fe_backend/command.hpp"
#include "study/runner.hpp"
#include "study/store.hpp"

using namespace prestretch;
namespace fs = std::filesystem;

namespace {
double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

int main() {
  const fs::path root = fs::temp_directory_path() / ("prestretch-bench-study-" + std::to_string(getpid()));
  fs::remove_all(root);
  fs::create_directories(root);

  {  // store
    auto store = study::Store::open(root / "store", "bench", {});
    const int n = 2000;
    std::vector<fe_backend::NamedValues> pts(n, {{"a", 0.1}, {"b", 0.2}, {"c", 0.3}, {"d", 0.4}, {"e", 0.5}});
    auto t0 = std::chrono::steady_clock::now();
    const auto ids = store.add_points("doe", pts);
    const double insert = since(t0);
    fe_backend::Evaluation ev;
    ev.responses = {{"r", 0.519}, {"m_e", 970.0}};
    ev.diagnostics = {{"iterations", 12}};
    t0 = std::chrono::steady_clock::now();
    for (auto id : ids) {
      store.mark_running(id, "h");
      store.finish(id, ev, "h");
    }
    const double commit = since(t0);
    t0 = std::chrono::steady_clock::now();
    const auto all = store.points();
    const double read = since(t0);
    std::printf("store: %d points inserted in one transaction %.3f s; mark_running + finish per point %.1f us "
                "(%.0f points/s); reading all %.3f s\n",
                n, insert, 1e6 * commit / n, n / commit, read);
  }

  {  // command backend overhead
    std::ofstream(root / "in.txt") << "x = {{x}}\n";
    fe_backend::CommandOptions o;
    o.command = {"sh", "-c", "echo 'y = 1' > responses.txt"};
    o.templates = {root / "in.txt"};
    o.responses = {"y"};
    o.work_root = root / "work";
    o.keep_work_dirs = false;
    fe_backend::CommandBackend backend(o);
    const int n = 200;
    auto t0 = std::chrono::steady_clock::now();
    int ok = 0;
    for (int i = 0; i < n; ++i) ok += backend.evaluate({{"x", i * 0.01}}).status == fe_backend::Status::ok;
    const double t = since(t0);
    std::printf("command backend: %d/%d evaluations of `sh -c echo`, %.2f ms per point (work dir, template, "
                "fork/exec, wait, parse)\n",
                ok, n, 1e3 * t / n);
  }

  for (int jobs : {1, 2}) {  // whole analytic study
    const fs::path dir = root / ("study" + std::to_string(jobs));
    fs::create_directories(dir);
    std::ofstream(dir / "s.toml") << "[study]\noutput = 'out'\n[doe]\nmethod = 'lhs'\npoints = 150\n"
                                     "[backend]\ntype = 'analytic'\nfunction = 'friedman'\n[targets]\ny = 14.0\n"
                                     "[sobol]\nsamples = 8192\nbootstrap = 100\n[verification]\ntolerance = 0.01\n";
    study::RunOptions opt;
    opt.jobs = jobs;
    opt.progress = 0;
    const auto def = study::load_study(dir / "s.toml");
    auto t0 = std::chrono::steady_clock::now();
    const auto summary = study::run_study(def, opt);
    const double total = since(t0);
    t0 = std::chrono::steady_clock::now();
    const auto again = study::run_study(def, opt);
    const double resume = since(t0);
    std::printf("friedman study, 150 LHS points, jobs %d: %d points in %.2f s (design + evaluations + fit + Sobol "
                "8192x7 + SLSQP + %d verification + report); rerun with nothing to evaluate %.2f s\n",
                jobs, summary.done, total, summary.done - 150 - 3, resume);
    (void)again;
  }
  fs::remove_all(root);
  return 0;
}
