#include "cli/commands.h"

namespace cage::cli {

void RegisterEvalCommands(CommandGroups& groups) {}

}  // namespace cage::cli
