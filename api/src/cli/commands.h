// The `cage` command line: one CLI11 app with git-style subcommands. Each module's commands are
// registered by its own file (cli_<area>.cc, bench_<what>.cc). A command that fails throws
// CLI::RuntimeError(exit_code) after printing its message; main() turns it into the exit code.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <iostream>
#include <string>
#include <string_view>

#include "cage/kg/query.h"
#include "cage/kg/status.h"

namespace cage::cli {

// Exit codes shared by every command (documented in `cage --help`).
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;        // a local error (bad input, missing file)
inline constexpr int kExitUsage = 2;        // bad command line (CLI11 parse error)
inline constexpr int kExitRejected = 3;     // the context was rejected (no suitable grasp)
inline constexpr int kExitErrorReply = 4;   // the server answered with an error
inline constexpr int kExitNoServer = 5;     // no server found / server lost
inline constexpr int kExitTimeout = 6;      // no reply within the timeout (a silent server says "not answering")
inline constexpr int kExitPermissionDenied = 7;  // DDS Security refused the credentials or the request
inline constexpr int kExitNoSlot = 8;       // no free DDS participant slot on this machine (--max-participants)
inline constexpr int kExitConflict = 9;     // a teach id already used for another label (cage teach)

struct CommandGroups {
  CLI::App* root = nullptr;
  CLI::App* bench = nullptr;  // `cage bench <what>`
};

void RegisterGraphCommands(CommandGroups& groups);     // cli_graph.cc:    graph ... (cli_graph_internal.h)
void RegisterTrainCommands(CommandGroups& groups);     // cli_train.cc:    train
void RegisterEvalCommands(CommandGroups& groups);      // cli_eval.cc:     eval
void RegisterServiceCommands(CommandGroups& groups);   // cli_service.cc:  rank, explain; serve (cli_serve.cc), demo
void RegisterPerceiveCommands(CommandGroups& groups);  // cli_perceive.cc: perceive
void RegisterSecurityCommands(CommandGroups& groups);  // cli_security.cc: security init, check
void RegisterTeachCommands(CommandGroups& groups);     // cli_teach.cc:    teach
void RegisterAskCommand(CommandGroups& groups);        // cli_ask.cc:      ask

// The benchmarks, one file each (bench_<what>.cc): `cage bench <what>` prints its figures and
// same-run ratios against a baseline.
void RegisterGraphBench(CommandGroups& groups);     // bench_graph.cc:    the store vs Sord
void RegisterTrainBench(CommandGroups& groups);     // bench_train.cc:    training and scoring (vs PyTorch)
void RegisterRankBench(CommandGroups& groups);      // bench_rank.cc:     the DDS service vs ddsperf
void RegisterExplainBench(CommandGroups& groups);   // bench_explain.cc:  faithfulness (ERASER) and cost of explanations
void RegisterPerceiveBench(CommandGroups& groups);  // bench_perceive.cc: perception stages
void RegisterSparqlBench(CommandGroups& groups);    // bench_sparql.cc: SPARQL vs Oxigraph
void RegisterInspectCommand(CommandGroups& groups); // cli_inspect.cc: SPARQL over HTTP and the web inspector
void RegisterStoreBench(CommandGroups& groups);     // bench_store.cc:    the store's content checksums
void RegisterBackendsBench(CommandGroups& groups);  // bench_backends.cc: SQLite and PostgreSQL side by side
void RegisterTeachBench(CommandGroups& groups);     // bench_teach.cc:    teach, retrain and a model swap under load
void RegisterScaleBench(CommandGroups& groups);     // bench_scale.cc:    learning on graphs N times SG14000-R
void RegisterRetrainBench(CommandGroups& groups);   // bench_retrain.cc:  bounded vs full retraining (MAP)

// --security PATH --role NAME (DDS Security, api/security.h) on every DDS command.
struct SecurityArgs;  // service_common.h
void AddSecurityOptions(CLI::App* cmd, SecurityArgs* args);  // cli_security.cc

// `cage graph query --remote`: implemented with the DDS client in cli_service.cc.
// `print` (when set) prints the answer instead of its table or JSON (a SPARQL answer's formats).
int RunRemoteGraphQuery(const std::string& text, size_t limit, int domain, int timeout_ms,
                        const std::string& config_xml, int max_participants, const SecurityArgs& security,
                        bool json, const std::function<int(const kg::QueryResult&)>& print = nullptr);

// Every command's error line: prints "<who>: <message>" to stderr ("cage graph show: unknown node
// cage:mug_2 ...") and returns `code`, the exit code the command then ends with.
inline int Fail(std::string_view who, std::string_view message, int code = kExitError) {
  std::cerr << who << ": " << message << "\n";
  return code;
}
inline int Fail(std::string_view who, const Status& status, int code = kExitError) {
  return Fail(who, status.ToString(), code);
}

// Throws CLI::RuntimeError(code) when code != 0 (use at the end of a subcommand callback).
inline void ExitWith(int code) {
  if (code != 0) throw CLI::RuntimeError(code);
}

}  // namespace cage::cli
