// prestretch: surrogate-based calibration from the command line.
#include <cstdio>
#include <exception>

#include "cli/commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"prestretch: design of experiments, RBF metamodels, Sobol sensitivity and SLSQP\n"
               "calibration of simulation models (analytic, external and embedded FE backends)",
               "prestretch"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "prestretch 0.1.0");
  using namespace prestretch::cli;
  register_doe(app);
  register_surrogate(app);
  register_sobol(app);
  register_optimize(app);
  register_fe(app);
  register_study(app);
  register_arm(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "prestretch: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
