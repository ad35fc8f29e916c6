#include "cli/commands.hpp"

namespace prestretch::cli {
void register_arm(CLI::App&) {}  // placeholder until the subcommand lands
}  // namespace prestretch::cli
