// The SQLite backend's model versions: cage_models (content by id) and cage_model_activations
// (which version is active, and who made it so); each change is a change-log commit so that
// followers see it (sqlite_changes.cc).

#include "sqlite_backend_internal.h"

namespace cage::kg::internal {

StatusOr<std::optional<StoredModel>> SqliteBackend::FindModel(std::string_view id) {
  CAGE_ASSIGN_OR_RETURN(std::vector<StoredModel> all, ListModels());
  for (StoredModel& v : all)
    if (v.id == id) return std::optional<StoredModel>(std::move(v));
  return std::optional<StoredModel>();
}

StatusOr<StoredModel> SqliteBackend::PutModel(std::string_view content, const StoredModelInfo& info) {
  const std::string id = ModelId(content);
  CAGE_RETURN_IF_ERROR(InWriteTransaction([&]() -> Status {
    Stmt ins(db_, "INSERT OR IGNORE INTO cage_models(id, created_ms, description, size, content) VALUES(?, ?, ?, ?, ?)");
    if (!ins.ok()) return SqliteError(db_, ins.rc(), options_.path, "cannot store the model");
    sqlite3_bind_text(ins.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
    sqlite3_bind_int64(ins.get(), 2, info.created_unix_ms ? info.created_unix_ms : NowUnixMs());
    sqlite3_bind_text(ins.get(), 3, info.description.data(), static_cast<int>(info.description.size()), SQLITE_STATIC);
    sqlite3_bind_int64(ins.get(), 4, static_cast<int64_t>(content.size()));
    sqlite3_bind_blob64(ins.get(), 5, content.data(), content.size(), SQLITE_STATIC);
    int rc = sqlite3_step(ins.get());
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot store the model");
    if (info.activate) {
      Stmt act(db_, "INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES(?, ?, ?)");
      if (!act.ok()) return SqliteError(db_, act.rc(), options_.path, "cannot activate the model");
      sqlite3_bind_text(act.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
      sqlite3_bind_int64(act.get(), 2, NowUnixMs());
      sqlite3_bind_text(act.get(), 3, info.by.data(), static_cast<int>(info.by.size()), SQLITE_STATIC);
      rc = sqlite3_step(act.get());
      if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot activate the model");
    }
    return LogCommit(kModelsCommit, nullptr).status();
  }));
  CAGE_ASSIGN_OR_RETURN(std::optional<StoredModel> stored, FindModel(id));
  if (!stored) return InternalError(options_.path + ": model " + id + " was stored but is not listed");
  return std::move(*stored);
}

StatusOr<std::string> SqliteBackend::ReadModel(std::string_view id) {
  const std::string& path = options_.path;
  if (!has_log_) return NotFoundError("no model version " + std::string(id) + " in " + path + " (it holds no models)");
  Stmt q(db_, "SELECT content FROM cage_models WHERE id = ?");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read the model");
  sqlite3_bind_text(q.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
  const int rc = sqlite3_step(q.get());
  if (rc == SQLITE_DONE) return NotFoundError("no model version " + std::string(id) + " in " + path + " (see `cage models`)");
  if (rc != SQLITE_ROW) return SqliteError(db_, rc, path, "cannot read the model");
  std::string content(ColumnBlob(q.get(), 0));
  if (ModelId(content) != id)
    return DataLossError(path + " is corrupt: model " + std::string(id) + " no longer hashes to its id");
  return content;
}

StatusOr<std::vector<StoredModel>> SqliteBackend::ListModels() {
  std::vector<StoredModel> out;
  if (!has_log_) return out;
  const std::string& path = options_.path;
  Stmt q(db_,
         "SELECT m.id, m.created_ms, m.description, m.size, a.at_ms, a.activated_by,"
         " a.seq = (SELECT max(seq) FROM cage_model_activations)"
         " FROM cage_models m"
         " LEFT JOIN (SELECT id, max(seq) AS seq FROM cage_model_activations GROUP BY id) last ON last.id = m.id"
         " LEFT JOIN cage_model_activations a ON a.seq = last.seq"
         " ORDER BY m.created_ms, m.id");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot list the models");
  int rc;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    StoredModel v;
    v.id = ColumnText(q.get(), 0);
    v.created_unix_ms = sqlite3_column_int64(q.get(), 1);
    v.description = ColumnText(q.get(), 2);
    v.size_bytes = static_cast<uint64_t>(sqlite3_column_int64(q.get(), 3));
    v.activated_unix_ms = sqlite3_column_int64(q.get(), 4);
    v.activated_by = ColumnText(q.get(), 5);
    v.active = sqlite3_column_int(q.get(), 6) == 1;
    out.push_back(std::move(v));
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot list the models");
  return out;
}

Status SqliteBackend::ActivateModel(std::string_view id, std::string_view by) {
  return InWriteTransaction([&]() -> Status {
    {
      Stmt q(db_, "SELECT 1 FROM cage_models WHERE id = ?");
      if (!q.ok()) return SqliteError(db_, q.rc(), options_.path, "cannot activate the model");
      sqlite3_bind_text(q.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
      if (sqlite3_step(q.get()) != SQLITE_ROW)
        return NotFoundError("no model version " + std::string(id) + " in " + options_.path + " (see `cage models`)");
    }
    Stmt act(db_, "INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES(?, ?, ?)");
    if (!act.ok()) return SqliteError(db_, act.rc(), options_.path, "cannot activate the model");
    sqlite3_bind_text(act.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
    sqlite3_bind_int64(act.get(), 2, NowUnixMs());
    sqlite3_bind_text(act.get(), 3, by.data(), static_cast<int>(by.size()), SQLITE_STATIC);
    const int rc = sqlite3_step(act.get());
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot activate the model");
    return LogCommit(kModelsCommit, nullptr).status();
  });
}

}  // namespace cage::kg::internal
