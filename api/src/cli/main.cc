// `cage` — the Context-Aware Grasping Engine command line.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "cli/commands.h"

int main(int argc, char** argv) {
  CLI::App app{
      "CAGE — Context-Aware Grasping Engine.\n"
      "Ranks a robot's grasp candidates by p(suitable | grasp, context) with a Wide&Deep model\n"
      "over a knowledge graph of objects, parts, affordances, materials, tasks and states,\n"
      "and explains the ranking.\n\n"
      "Exit codes: 0 ok, 1 error, 2 usage, 3 context rejected, 4 error reply from the server,\n"
      "5 no server / server lost, 6 timeout (or the server is not answering), 7 refused by DDS Security,\n"
      "8 no free DDS participant slot on this machine (see --max-participants), 9 conflict (a teach id\n"
      "already used for another label).",
      "cage"};
  app.require_subcommand(1);
  // Log lines (warnings of the client, the server's log) go to standard error: standard output
  // is the command's result, which --json keeps JSON.
  spdlog::default_logger()->sinks().clear();
  spdlog::default_logger()->sinks().push_back(std::make_shared<spdlog::sinks::stderr_color_sink_mt>());
  app.set_version_flag("--version", "cage 0.1.0");
  cage::cli::CommandGroups groups;
  groups.root = &app;
  groups.bench = app.add_subcommand("bench", "Benchmarks that print figures and ratios against a baseline");
  groups.bench->require_subcommand(1);
  cage::cli::RegisterGraphCommands(groups);
  cage::cli::RegisterTrainCommands(groups);
  cage::cli::RegisterEvalCommands(groups);
  cage::cli::RegisterServiceCommands(groups);
  cage::cli::RegisterPerceiveCommands(groups);
  cage::cli::RegisterSecurityCommands(groups);
  cage::cli::RegisterTeachCommands(groups);
  cage::cli::RegisterAskCommand(groups);
  cage::cli::RegisterGraphBench(groups);
  cage::cli::RegisterStoreBench(groups);
  cage::cli::RegisterBackendsBench(groups);
  cage::cli::RegisterTeachBench(groups);
  cage::cli::RegisterScaleBench(groups);
  cage::cli::RegisterRetrainBench(groups);
  cage::cli::RegisterTrainBench(groups);
  cage::cli::RegisterRankBench(groups);
  cage::cli::RegisterExplainBench(groups);
  cage::cli::RegisterPerceiveBench(groups);
  cage::cli::RegisterSparqlBench(groups);
  cage::cli::RegisterInspectCommand(groups);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::RuntimeError& e) {
    return app.exit(e);  // a command's own exit code (kExit*), message already printed
  } catch (const CLI::ParseError& e) {
    app.exit(e);  // prints CLI11's message and usage hint
    return cage::cli::kExitUsage;
  } catch (const std::exception& e) {
    // A library's exception that a module let through is a bug, reported as an error (exit 1),
    // never an abort.
    std::fprintf(stderr, "cage: internal error (please report it): %s\n", e.what());
    return cage::cli::kExitError;
  } catch (...) {
    std::fprintf(stderr, "cage: internal error (please report it): an unknown exception\n");
    return cage::cli::kExitError;
  }
  return 0;
}
