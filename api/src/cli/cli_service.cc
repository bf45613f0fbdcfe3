#include "cli/commands.h"

namespace cage::cli {

void RegisterServiceCommands(CommandGroups& groups) {}

}  // namespace cage::cli

namespace cage::cli {
int RunRemoteGraphQuery(const std::string&, size_t, int, int, const std::string&, bool) { return kExitError; }
}  // namespace cage::cli
