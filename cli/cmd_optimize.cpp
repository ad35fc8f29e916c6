#include "cli/commands.hpp"

namespace prestretch::cli {
void register_optimize(CLI::App&) {}  // placeholder until the subcommand lands
}  // namespace prestretch::cli
