#include "cli/commands.h"

namespace cage::cli {

void RegisterPerceiveCommands(CommandGroups& groups) {}

}  // namespace cage::cli
