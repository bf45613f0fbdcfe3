// Model versions, and the store's record of them: the models a CAGE service has served live in
// its knowledge graph, beside the labels they were trained on.
//
// A version names a model by its content and its training time: `<hash>@<trained_at>`, e.g.
// `3f9a0c1d22b7e845@2026-12-15T19:41:31.123Z`. The hash is the first 16 hex digits of XXH3-64
// over the model file's bytes (WideDeepModel::Serialize), so two servers serving the same bytes
// name the same version; the time is when training finished (UTC), or, for a model file whose
// training the store has no record of, the file's modification time. Every rank and explain
// reply names the version that answered (RankReply::model_version).
//
// In the graph (kg/vocab/cage.ttl), one node per version, `cage:model_<hash>` a cage:Model:
//   cage:modelHash, cage:trainedAt (xsd:string), cage:modelStatus ("accepted", "refused",
//   "imported"), cage:trainingLabels (labels it was trained on), cage:holdoutMap and
//   cage:baselineMap (its MAP and the serving model's on the held-out slice when it was
//   checked), cage:description (why it was refused), cage:modelData (the model file, hex;
//   refused versions carry none), and `cage:models cage:activeModel <node>`: what a service
//   serves at start and after a rollback. Everything goes through kg::TripleStore's batches, so
//   every store backend carries it, atomically and durably.
//
//   auto version = ModelVersion::Of(model, UtcNow());
//   CAGE_RETURN_IF_ERROR(RegisterModel(store, model, {.version = version, .status = "accepted"}, true));
//   auto listed = ListModels(store);                 // newest first
//   auto model = LoadRegisteredModel(store, "3f9a");  // a unique hash prefix
//
// Thread safety: as kg::TripleStore (the Register/Activate calls write it: Apply's rules).
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

class WideDeepModel;

// "2026-12-15T19:41:31.123Z" (UTC, milliseconds): sorts as time does.
std::string UtcTimestamp(std::chrono::system_clock::time_point t);
inline std::string UtcNow() { return UtcTimestamp(std::chrono::system_clock::now()); }

// The first 16 hex digits of XXH3-64 of `bytes`.
std::string ContentHash(std::string_view bytes);

struct ModelVersion {
  std::string hash;        // ContentHash of the model file's bytes
  std::string trained_at;  // UtcTimestamp; "" = unknown
  // "<hash>@<trained_at>" ("<hash>" when the time is unknown).
  std::string ToString() const;
  static ModelVersion Of(const WideDeepModel& model, std::string trained_at);
  friend bool operator==(const ModelVersion&, const ModelVersion&) = default;
};

}  // namespace cage::embeddings
