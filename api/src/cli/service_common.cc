// What the service commands share (service_common.h): the one store opener of every command,
// the DDS options and exit codes, and the model a served store keeps.
#include <chrono>
#include <filesystem>
#include <memory>
#include <string>

#include "cage/api/config.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/input.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {

StatusOr<std::string> ReadTextFile(const std::string& path) { return kg::ReadInputFile(path, kg::InputKind::kRequest); }

StatusOr<std::unique_ptr<kg::TripleStore>> LoadStore(const std::string& path, bool writable, std::string_view missing_hint) {
  auto format = kg::RdfFormatFromPath(path);
  std::error_code ec;
  if (!format.ok() && !writable && !kg::IsPostgresUri(path) && !std::filesystem::exists(path, ec))
    return NotFoundError("store file '" + path + "' does not exist (create one with `cage graph import --store " + path +
                         " --sg14000 ../shared/datasets/sg14000`" + std::string(missing_hint) + ")");
  if (format.ok()) {
    auto store = kg::TripleStore::InMemory();
    auto summary = kg::ImportRdfFile(*store, path, *format);
    if (!summary.ok()) return summary.status();
    return store;
  }
  return kg::TripleStore::Open({.path = path, .validate = true, .read_only = !writable});
}

bool IsDatabaseStore(const std::string& path) { return !kg::RdfFormatFromPath(path).ok(); }

int ExitCodeForCall(const Status& status) {
  switch (status.code()) {
    case StatusCode::kOk: return kExitOk;
    case StatusCode::kUnavailable: return kExitNoServer;
    case StatusCode::kDeadlineExceeded: return kExitTimeout;
    case StatusCode::kPermissionDenied: return kExitPermissionDenied;
    case StatusCode::kResourceExhausted: return kExitNoSlot;
    default: return kExitErrorReply;
  }
}

void AddDdsOptions(CLI::App* cmd, DdsArgs* args, bool with_timeout) {
  cmd->add_option("--domain", args->domain, "DDS domain id (0-232)")->capture_default_str();
  cmd->add_option("--config", args->config,
                  "Cyclone DDS configuration: loopback (built-in, lo only), default (CYCLONEDDS_URI), "
                  "or an XML file")
      ->capture_default_str();
  cmd->add_option("--max-participants", args->max_participants,
                  "With the loopback configuration: processes per DDS domain on this machine (default: "
                  "CAGE_DDS_MAX_PARTICIPANTS, else 32; the same on every process of the domain)");
  if (with_timeout) cmd->add_option("--timeout-ms", args->timeout_ms, "Reply timeout")->capture_default_str();
  AddSecurityOptions(cmd, &args->security);
}

StatusOr<api::DdsOptions> ToDds(const DdsArgs& args) {
  CAGE_RETURN_IF_ERROR(api::CheckDomainId(args.domain));
  CAGE_ASSIGN_OR_RETURN(std::string xml, api::ResolveConfigXml(args.config, args.max_participants));
  CAGE_ASSIGN_OR_RETURN(api::SecurityOptions security, ToSecurity(args.security));
  return api::DdsOptions{.domain = args.domain, .config_xml = std::move(xml), .security = std::move(security)};
}

// Bad options are usage errors; a --security folder or profile that is missing is a local one.
int ExitCodeForOptions(const Status& status) {
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError;
}

StatusOr<Engine> LoadEngine(const std::string& store_path, const std::string& model_path, bool writable) {
  Engine e;
  CAGE_ASSIGN_OR_RETURN(e.store, LoadStore(store_path, writable));
  CAGE_ASSIGN_OR_RETURN(e.ranker, embeddings::Ranker::FromModelFile(*e.store, model_path));
  return e;
}

// A ranker for the model version `v` kept in the store (docs/knowledge-graph.md, "Model
// versions"); the version it names is `<id>@<created>`, the id being the content hash.
StatusOr<std::unique_ptr<embeddings::Ranker>> RankerForStoredModel(const kg::TripleStore& store, const kg::StoredModel& v,
                                                                   std::shared_ptr<embeddings::PrecedentWalk> precedents) {
  CAGE_ASSIGN_OR_RETURN(std::string bytes, store.ReadModel(v.id));
  auto model = embeddings::WideDeepModel::Deserialize(bytes);
  if (!model.ok()) return Status(model.status().code(), "stored model version " + v.id + ": " + model.status().message());
  const embeddings::ModelVersion version{
      v.id, embeddings::UtcTimestamp(std::chrono::system_clock::time_point(std::chrono::milliseconds(v.created_unix_ms)))};
  return embeddings::Ranker::FromModel(store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(model).value()),
                                       version.ToString(), std::move(precedents));
}

}  // namespace cage::cli
