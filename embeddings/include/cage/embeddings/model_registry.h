// Model versions: how a CAGE model is named, wherever it is kept.
//
// A version names a model by its content and its training time: `<hash>@<trained_at>`, e.g.
// `3f9a0c1d22b7e845@2026-12-15T19:41:31.123Z`. The hash is the first 16 hex digits of XXH3-64
// over the model file's bytes (WideDeepModel::Serialize), so two servers serving the same bytes
// name the same version; the time is when training finished (UTC), or, for a model file whose
// training the store has no record of, the file's modification time. Every rank and explain
// reply names the version that answered (RankReply::model_version).
//
// The store's record of versions is kg::TripleStore's (docs/knowledge-graph.md, "Model
// versions"): PutModel keeps a model file's bytes under its hash with the time it was trained,
// a description and who activated it; ListModels, ActiveModel, ReadModel and ActivateModel (a
// rollback is activating an older id) read and switch them, on SQLite and PostgreSQL alike,
// each one transaction. `cage serve` without --model serves the active version and follows
// activations; its background retraining (`--retrain-*`) puts every model it trains there —
// accepted ones activated, refused ones not, their held-out figures in the description.
// `cage models` (= `cage graph models`) lists them and rolls back.
//
//   auto version = ModelVersion::Of(model, UtcNow());                // "<hash>@<time>"
//   auto stored = store.PutModel(model.Serialize(), {.description = "...", .by = "me"});
//   ModelVersion v{stored->id, UtcTimestamp(created)};               // the same name, from the store
//
// Thread safety: the functions below are pure (UtcNow reads the clock).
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
