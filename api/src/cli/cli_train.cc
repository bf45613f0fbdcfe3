#include "cli/commands.h"

namespace cage::cli {

void RegisterTrainCommands(CommandGroups& groups) {}

}  // namespace cage::cli
