#include "cli/commands.h"
#include "cli/service_common.h"
namespace cage::cli {
void RegisterDemoCommand(CommandGroups& groups) {}
}  // namespace cage::cli
