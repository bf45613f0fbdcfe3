// Helpers shared by the commands (service_common.cc; the reply formats: reply_format.cc): the one
// store opener, loading a ranker, printing rank replies, mapping statuses to exit codes.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "cage/api/config.h"
#include "cage/embeddings/rank_request.h"
#include "cage/embeddings/precedent_walk.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace CLI {
class App;
}

namespace cage::cli {

// --security PATH --role NAME (DDS Security, api/security.h) on every DDS command.
struct SecurityArgs {
  std::string path, role;
};

// The DDS options every client command takes: --domain, --config, --max-participants,
// --security/--role and (with_timeout) --timeout-ms.
struct DdsArgs {
  int domain = api::kDefaultDomain;
  std::string config = "loopback";
  int timeout_ms = 2000;
  int max_participants = 0;  // <= 0: CAGE_DDS_MAX_PARTICIPANTS, else api::kDefaultMaxParticipants
  SecurityArgs security;
};
void AddDdsOptions(CLI::App* cmd, DdsArgs* args, bool with_timeout);
// kInvalidArgument for a bad domain id, kNotFound for an unreadable --config file.
StatusOr<api::DdsOptions> ToDds(const DdsArgs& args);

// The store a command names, the one opener of the command line: .ttl / .nt are imported into a
// validating in-memory store; anything else is opened as a SQLite store or a postgresql:// URI,
// read-only unless `writable`. A read-only SQLite file that does not exist is kNotFound saying
// how to create one (`missing_hint` is appended to that advice, e.g. ", or pass --data DIR").
StatusOr<std::unique_ptr<kg::TripleStore>> LoadStore(const std::string& path, bool writable = false,
                                                     std::string_view missing_hint = "");
// A store and a ranker loaded from files (`cage serve --model`, `cage rank --offline`).
struct Engine {
  std::unique_ptr<kg::TripleStore> store;
  std::unique_ptr<embeddings::Ranker> ranker;
};
StatusOr<Engine> LoadEngine(const std::string& store_path, const std::string& model_path, bool writable = false);
// A ranker serving the stored model version `v` (its bytes from the store's registry), named
// "<id>@<created>" in every reply.
StatusOr<std::unique_ptr<embeddings::Ranker>> RankerForStoredModel(const kg::TripleStore& store, const kg::StoredModel& v,
                                                                   std::shared_ptr<embeddings::PrecedentWalk> precedents = nullptr);
// True for a SQLite store or a postgresql:// URI (what LoadStore does not read into memory).
bool IsDatabaseStore(const std::string& path);

// The readable form of a reply: the context's shared trace steps (if any), one row per ranked
// grasp (rank, id, part, the three probabilities) and, when the grasps carry traces, each
// grasp's brief explanation under it.
std::string FormatRankReply(const embeddings::RankRequest& request, const embeddings::RankReply& reply);
// The steps a rank reply shares among its grasps (RankReply::context_steps): the context's
// graph facts once, wrapped, then any other step's text on its own line.
std::string FormatContextSteps(const std::vector<embeddings::TraceStep>& steps, const std::string& indent);
// "<id> at position (x, y, z) m, orientation w x y z (...) in frame <frame>", or that it has no
// stored pose.
std::string FormatPose(const embeddings::RankedGrasp& grasp);
// One grasp's explanation: summary line, then one readable line per trace step.
std::string FormatTrace(const embeddings::RankedGrasp& grasp, const std::string& indent);
// The same, condensed for tables: summary, strongest learned terms, network, distinct
// precedents, the first graph facts, and any unknown-vocabulary or rejection note.
std::string FormatTraceBrief(const embeddings::RankedGrasp& grasp, const std::string& indent);

// Exit code for bad options: kExitUsage for kInvalidArgument, else kExitError (a --security
// folder or profile that is missing is a local error).
int ExitCodeForOptions(const Status& status);
// Exit code for a failed client call: no server / lost -> kExitNoServer, timeout ->
// kExitTimeout, refused by DDS Security -> kExitPermissionDenied, anything else (the server's
// error reply) -> kExitErrorReply.
int ExitCodeForCall(const Status& status);
// Exit code for a participant that could not be created (Client::Connect, Server::Start):
// kExitPermissionDenied for refused credentials, kExitNoSlot when no DDS participant slot is
// free, kExitNoServer when DDS is unavailable, kExitError for a missing or malformed file
// (cli_security.cc).
int ExitCodeForSecurity(const Status& status);

// The credentials --security/--role name (none without --security; --role alone is an error).
StatusOr<api::SecurityOptions> ToSecurity(const SecurityArgs& args);  // cli_security.cc
// Exit code for a failed Client::Connect: no participant slot -> kExitNoSlot, else kExitNoServer.
int ExitCodeForConnect(const Status& status);

// Reads a whole request file, bounded (kg::ReadInputFile, InputKind::kRequest).
StatusOr<std::string> ReadTextFile(const std::string& path);

}  // namespace cage::cli

namespace cage::cli {
struct CommandGroups;
void RegisterServeCommand(CommandGroups& groups);  // cli_serve.cc: cage serve
void RegisterDemoCommand(CommandGroups& groups);  // demo.cc
void RegisterStatusCommand(CommandGroups& groups);  // cli_status.cc: cage status (replicas)
void RegisterFailoverBench(CommandGroups& groups);  // bench_failover.cc: cage bench failover, soak
}  // namespace cage::cli
