#include "cli/commands.h"

namespace cage::cli {

void RegisterGraphCommands(CommandGroups& groups) {}

}  // namespace cage::cli
