#pragma once
// Each subcommand of the `prestretch` tool registers itself on the top-level app.
// Callbacks throw on bad input; main() prints the message and exits non-zero.
#include <CLI/CLI.hpp>

namespace prestretch::cli {

void register_doe(CLI::App& app);        // cmd_doe.cpp
void register_surrogate(CLI::App& app);  // cmd_surrogate.cpp: fit, predict
void register_sobol(CLI::App& app);      // cmd_sobol.cpp
void register_optimize(CLI::App& app);   // cmd_optimize.cpp
void register_fe(CLI::App& app);         // cmd_fe.cpp: fe run
void register_study(CLI::App& app);      // cmd_study.cpp: study run|status|report
void register_arm(CLI::App& app);        // cmd_arm.cpp: arm mesh|run|scenarios

}  // namespace prestretch::cli
