// The backend of a store without a path: nothing is persisted and nobody else writes, so a
// commit only counts, and model versions live in this map.
#include <algorithm>
#include <map>
#include <thread>

#include "store_backend_internal.h"

namespace cage::kg::internal {
namespace {

class MemoryBackend : public StoreBackend {
 public:
  Status Load(StoreIndex& index) override {
    index.FinishLoad();
    return Status::Ok();
  }
  StatusOr<StoreChanges> ReadChanges(const StoreIndex&) override {
    StoreChanges none;
    none.seq = seq_;
    return none;
  }
  Status BeginWrite() override { return Status::Ok(); }
  Status Commit(const StoreIndex&, const PreparedBatch&) override {
    ++seq_;
    return Status::Ok();
  }
  void AbortWrite() override {}
  StatusOr<bool> WaitForChange(std::chrono::milliseconds timeout) override {
    std::this_thread::sleep_for(timeout);
    return false;
  }

  StatusOr<StoredModel> PutModel(std::string_view content, const StoredModelInfo& info) override {
    const std::string id = ModelId(content);
    auto [it, added] = models_.try_emplace(id);
    if (added) {
      StoredModel& v = it->second.version;
      v.id = id;
      v.created_unix_ms = info.created_unix_ms ? info.created_unix_ms : NowUnixMs();
      v.description = info.description;
      v.size_bytes = content.size();
      it->second.content = std::string(content);
    }
    ++seq_;
    if (info.activate) CAGE_RETURN_IF_ERROR(ActivateModel(id, info.by));
    return Find(id);
  }
  StatusOr<std::string> ReadModel(std::string_view id) override {
    auto it = models_.find(std::string(id));
    if (it == models_.end()) return NotFoundError("no model version " + std::string(id) + " in this store");
    return it->second.content;
  }
  StatusOr<std::vector<StoredModel>> ListModels() override {
    std::vector<StoredModel> out;
    for (const auto& [id, m] : models_) {
      out.push_back(m.version);
      out.back().active = id == active_;
    }
    std::sort(out.begin(), out.end(), [](const StoredModel& a, const StoredModel& b) {
      return a.created_unix_ms != b.created_unix_ms ? a.created_unix_ms < b.created_unix_ms : a.id < b.id;
    });
    return out;
  }
  Status ActivateModel(std::string_view id, std::string_view by) override {
    auto it = models_.find(std::string(id));
    if (it == models_.end()) return NotFoundError("no model version " + std::string(id) + " in this store");
    it->second.version.activated_unix_ms = NowUnixMs();
    it->second.version.activated_by = std::string(by);
    active_ = it->first;
    ++seq_;
    return Status::Ok();
  }

 private:
  StatusOr<StoredModel> Find(const std::string& id) {
    CAGE_ASSIGN_OR_RETURN(auto all, ListModels());
    for (StoredModel& v : all)
      if (v.id == id) return std::move(v);
    return NotFoundError("no model version " + id + " in this store");
  }

  struct Stored {
    StoredModel version;
    std::string content;
  };
  std::map<std::string, Stored> models_;
  std::string active_;
};

}  // namespace

std::unique_ptr<StoreBackend> MakeMemoryBackend() { return std::make_unique<MemoryBackend>(); }

}  // namespace cage::kg::internal
