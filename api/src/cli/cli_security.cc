// `cage security init DIR` (a demo PKI, api/security.h) and `cage security check` (the checks a
// participant's files get before it is created, printed).
#include <cstdio>
#include <memory>

#include "cage/api/security.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {

namespace {

struct InitArgs {
  std::string dir, subject = "/O=CAGE demo";
  int days = 365;
};

int RunInit(const InitArgs& args) {
  api::DemoPkiOptions options;
  options.dir = args.dir;
  options.days = args.days;
  options.subject = args.subject;
  auto summary = api::MakeDemoPki(options);
  if (!summary.ok()) {
    std::fprintf(stderr, "error: %s\n", summary.status().ToString().c_str());
    return summary.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError;
  }
  std::printf("%s", summary->ToString().c_str());
  return kExitOk;
}

struct CheckArgs {
  std::string security, role;
  int domain = 0;
};

int RunCheck(const CheckArgs& args) {
  auto security = api::ResolveSecurity(args.security, args.role);
  if (!security.ok()) {
    std::fprintf(stderr, "error: %s\n", security.status().ToString().c_str());
    return kExitError;
  }
  auto report = api::CheckSecurity(*security, args.domain);
  if (!report.ok()) {
    std::fprintf(stderr, "error: %s\n", report.status().ToString().c_str());
    return ExitCodeForSecurity(report.status());
  }
  std::printf("ok: %s (domain %d)\n", report->ToString().c_str(), args.domain);
  return kExitOk;
}

}  // namespace

int ExitCodeForSecurity(const Status& status) {
  switch (status.code()) {
    case StatusCode::kPermissionDenied: return kExitPermissionDenied;
    case StatusCode::kResourceExhausted: return kExitNoSlot;
    case StatusCode::kUnavailable: return kExitNoServer;
    default: return kExitError;
  }
}

void AddSecurityOptions(CLI::App* cmd, SecurityArgs* args) {
  cmd->add_option("--security", args->path,
                  "DDS Security: a folder from `cage security init` (with --role) or a JSON profile of the six files");
  cmd->add_option("--role", args->role, "The role's credentials in the --security folder (server, robot, operator)");
}

StatusOr<api::SecurityOptions> ToSecurity(const SecurityArgs& args) {
  if (args.path.empty()) {
    if (!args.role.empty()) return InvalidArgumentError("--role " + args.role + " needs --security DIR");
    return api::SecurityOptions{};
  }
  return api::ResolveSecurity(args.path, args.role);
}

void RegisterSecurityCommands(CommandGroups& groups) {
  CLI::App* security = groups.root->add_subcommand("security", "DDS Security: a demo PKI, checking credentials");
  security->require_subcommand(1);
  {
    auto args = std::make_shared<InitArgs>();
    CLI::App* cmd = security->add_subcommand(
        "init", "Make a demo PKI in DIR with openssl: two CAs, server/robot/operator identities, signed governance "
                "and permissions documents (refuses to overwrite)");
    cmd->add_option("dir", args->dir, "Folder to create (must not exist, or be empty)")->required();
    cmd->add_option("--days", args->days, "Validity of the certificates and grants, in days")->capture_default_str();
    cmd->add_option("--subject", args->subject,
                    "Distinguished name every certificate shares, /K=V/... (each adds its CN)")
        ->capture_default_str();
    cmd->callback([args] { ExitWith(RunInit(*args)); });
  }
  {
    auto args = std::make_shared<CheckArgs>();
    CLI::App* cmd = security->add_subcommand(
        "check", "Check a role's files as a participant would before it is created (CAs, dates, signatures, grant)");
    cmd->add_option("--security", args->security, "A folder from `cage security init`, or a JSON profile")->required();
    cmd->add_option("--role", args->role, "The role (with a folder)");
    cmd->add_option("--domain", args->domain, "DDS domain the grant must cover")->capture_default_str();
    cmd->callback([args] { ExitWith(RunCheck(*args)); });
  }
}

}  // namespace cage::cli
