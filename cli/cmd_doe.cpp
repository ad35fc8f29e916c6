#include "cli/commands.hpp"

namespace prestretch::cli {
void register_doe(CLI::App&) {}  // placeholder until the subcommand lands
}  // namespace prestretch::cli
