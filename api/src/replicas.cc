#include "replicas.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>

#include "cage.h"
#include "cage/kg/hash.h"
#include "dds_util.h"
#include "wire.h"

namespace cage::api::internal {

namespace {

// The status topic's QoS: the service's (reliable, 500 ms liveliness lease) but transient-local
// with one sample per replica, so that a client that starts later reads every live replica's
// last status at discovery.
Qos StatusQos() {
  Qos q = ServiceQos(1);
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  return q;
}

StatusOr<dds_entity_t> StatusTopic(dds_entity_t participant) {
  const dds_entity_t topic = dds_create_topic(participant, &cage_idl_ReplicaStatus_desc, kStatusTopic, nullptr, nullptr);
  if (topic < 0) return DdsError(std::string("dds_create_topic ") + kStatusTopic, topic);
  return topic;
}

std::string HostName() {
  char host[256] = "";
  if (gethostname(host, sizeof host - 1) != 0) return "host";
  return host;
}

}  // namespace

std::string DefaultReplicaName() {
  const uint64_t r = SplitMix64(static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                         static_cast<uint64_t>(getpid()));
  char suffix[8];
  std::snprintf(suffix, sizeof suffix, "%04x", static_cast<unsigned>(r & 0xffff));
  return HostName() + "-" + std::to_string(getpid()) + "-" + suffix;
}

uint64_t RendezvousScore(uint64_t client, const std::string& replica) {
  // FNV-1a of the name, then mixed with the client id.
  return SplitMix64(Fnv1a64(replica) ^ SplitMix64(client));
}

// ---- StatusPublisher --------------------------------------------------------------------------

StatusOr<std::unique_ptr<StatusPublisher>> StatusPublisher::Start(dds_entity_t participant, std::string replica,
                                                                  std::function<ReplicaState()> state,
                                                                  std::chrono::milliseconds period) {
  std::unique_ptr<StatusPublisher> p(new StatusPublisher());
  CAGE_ASSIGN_OR_RETURN(const dds_entity_t topic, StatusTopic(participant));
  auto qos = StatusQos();
  p->writer_ = dds_create_writer(participant, topic, qos.get(), nullptr);
  if (p->writer_ < 0) return DdsError(std::string("dds_create_writer ") + kStatusTopic, p->writer_);
  p->replica_ = std::move(replica);
  p->host_ = HostName();
  p->started_unix_ms_ = std::chrono::duration_cast<std::chrono::milliseconds>(
                            std::chrono::system_clock::now().time_since_epoch())
                            .count();
  p->state_ = std::move(state);
  p->period_ = period.count() > 0 ? period : std::chrono::milliseconds(1000);
  p->Write(p->state_());  // at once: clients route to it from its first status
  p->thread_ = std::thread([raw = p.get()] { raw->Run(); });
  return p;
}

StatusPublisher::~StatusPublisher() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  // Unregistered (and so not alive for every reader) at once, not after the lease.
  if (writer_ > 0) dds_delete(writer_);
}

void StatusPublisher::Run() {
  std::string version, graph, store_error;
  auto next = std::chrono::steady_clock::now() + period_;
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return stop_; });
    if (stop_) return;
    lock.unlock();
    const ReplicaState s = state_();
    const auto now = std::chrono::steady_clock::now();
    if (now >= next || s.model_version != version || s.graph != graph || s.store_error != store_error) {
      version = s.model_version;
      graph = s.graph;
      store_error = s.store_error;
      Write(s);
      next = now + period_;
    }
    lock.lock();
  }
}

void StatusPublisher::Write(const ReplicaState& s) {
  cage_idl_ReplicaStatus sample{};
  CopyBounded(replica_, sample.replica);
  CopyBounded(s.model_version, sample.model_version);
  CopyBounded(s.store, sample.store);
  CopyBounded(s.graph, sample.graph);
  CopyBounded(s.store_error, sample.store_error);
  CopyBounded(host_, sample.host);
  sample.rank_requests = s.rank_requests;
  sample.explain_requests = s.explain_requests;
  sample.query_requests = s.query_requests;
  sample.other_replicas_requests = s.other_replicas_requests;
  sample.started_unix_ms = started_unix_ms_;
  sample.pid = getpid();
  const dds_return_t rc = dds_write(writer_, &sample);
  if (rc < 0) spdlog::warn("replica {}: writing its status: {}", replica_, dds_strretcode(rc));
}

// ---- ReplicaView ------------------------------------------------------------------------------

// Called by Cyclone for every change of a status writer's liveliness, one writer at a time
// (the status itself, read later, would merge changes: two replicas lost at once would show as
// one). Noted for Refresh, and the waiting calls are woken.
void ReplicaView::OnLivelinessChanged(dds_entity_t, const dds_liveliness_changed_status_t status, void* arg) {
  auto* view = static_cast<ReplicaView*>(arg);
  if (status.alive_count_change == 0 && status.not_alive_count_change == 0) return;
  {
    std::lock_guard<std::mutex> lock(view->events_mu_);
    if (view->events_.size() >= 1024) view->events_.erase(view->events_.begin());  // a client that never calls
    view->events_.push_back({status.last_publication_handle, status.alive_count_change > 0});
  }
  dds_set_guardcondition(view->wake_, true);
}

ReplicaView::~ReplicaView() {
  // The listener must not run once this object is gone (the participant outlives it briefly).
  if (reader_ > 0) dds_set_listener(reader_, nullptr);
}

Status ReplicaView::Init(dds_entity_t participant, const std::vector<dds_entity_t>& waitsets) {
  CAGE_ASSIGN_OR_RETURN(const dds_entity_t topic, StatusTopic(participant));
  auto qos = StatusQos();
  wake_ = dds_create_guardcondition(participant);
  if (wake_ < 0) return DdsError("dds_create_guardcondition", wake_);
  dds_listener_t* listener = dds_create_listener(this);
  dds_lset_liveliness_changed(listener, &ReplicaView::OnLivelinessChanged);
  reader_ = dds_create_reader(participant, topic, qos.get(), listener);
  dds_delete_listener(listener);
  if (reader_ < 0) return DdsError(std::string("dds_create_reader ") + kStatusTopic, reader_);
  for (dds_entity_t ws : waitsets) CAGE_RETURN_IF_ERROR(Attach(ws));
  return Status::Ok();
}

Status ReplicaView::Attach(dds_entity_t waitset) {
  CAGE_RETURN_IF_ERROR(AttachReadCondition(waitset, reader_, static_cast<dds_attach_t>(reader_)));
  const dds_return_t rc = dds_waitset_attach(waitset, wake_, static_cast<dds_attach_t>(wake_));
  if (rc < 0) return DdsError("dds_waitset_attach", rc);
  return Status::Ok();
}

bool ReplicaView::Refresh() {
  if (reader_ <= 0) return false;
  bool changed = false;
  std::vector<LivelinessEvent> events;
  {
    std::lock_guard<std::mutex> lock(events_mu_);
    events.swap(events_);
  }
  dds_set_guardcondition(wake_, false);
  while (true) {
    constexpr int kBatch = 16;
    void* samples[kBatch] = {nullptr};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(reader_, samples, infos, kBatch, kBatch);
    if (n <= 0) break;
    for (int i = 0; i < n; ++i) {
      const auto& s = *static_cast<const cage_idl_ReplicaStatus*>(samples[i]);
      const bool alive = infos[i].instance_state == DDS_IST_ALIVE;
      std::string name;
      if (infos[i].valid_data) {
        name = s.replica;
      } else {
        // A state change only (the replica left, died or was stopped): its key names it.
        cage_idl_ReplicaStatus key{};
        if (dds_instance_get_key(reader_, infos[i].instance_handle, &key) < 0) continue;
        name = key.replica;
      }
      ReplicaInfo& r = replicas_[name];
      if (r.alive != alive) changed = true;
      if (alive && !r.alive) last_arrival_ = std::chrono::steady_clock::now();
      r.alive = alive;
      r.name = name;
      if (infos[i].valid_data) {
        writer_of_[name] = infos[i].publication_handle;
        seen_any_ = true;
        suspects_.erase(name);  // it spoke again: ranked as usual
        r.model_version = s.model_version;
        r.store = s.store;
        r.graph = s.graph;
        r.store_error = s.store_error;
        r.host = s.host;
        r.pid = s.pid;
        r.started_unix_ms = s.started_unix_ms;
        r.rank_requests = s.rank_requests;
        r.explain_requests = s.explain_requests;
        r.query_requests = s.query_requests;
        r.other_replicas_requests = s.other_replicas_requests;
      }
    }
    dds_return_loan(reader_, samples, n);
    if (n < kBatch) break;
  }
  // Liveliness (after the samples: a status written just before its writer was lost is not
  // taken for a sign of life).
  for (const LivelinessEvent& e : events) {
    for (auto& entry : replicas_) {
      auto w = writer_of_.find(entry.first);
      if (w == writer_of_.end() || w->second != e.writer || entry.second.alive == e.alive) continue;
      entry.second.alive = e.alive;
      if (e.alive) last_arrival_ = std::chrono::steady_clock::now();
      changed = true;
    }
  }
  // Replicas gone for good are forgotten (a stopped one that resumes writes its status again).
  for (auto it = replicas_.begin(); it != replicas_.end();) {
    if (!it->second.alive && replicas_.size() > 64) {
      suspects_.erase(it->first);
      writer_of_.erase(it->first);
      it = replicas_.erase(it);
    } else {
      ++it;
    }
  }
  return changed;
}

bool ReplicaView::Alive(const std::string& name) const {
  auto it = replicas_.find(name);
  return it != replicas_.end() && it->second.alive;
}

std::vector<std::string> ReplicaView::Ranked(uint64_t client, const std::string& requested_version) const {
  // No version asked for: replicas that disagree would answer this client's requests with
  // different models, one or the other as the rendezvous order and fail-over pick them. All such
  // clients go to the one version of RoutedModelVersion.
  const std::string model_version = requested_version.empty() ? RoutedVersion() : requested_version;
  std::vector<std::pair<std::pair<bool, uint64_t>, std::string>> scored;
  for (const auto& entry : replicas_) {
    const ReplicaInfo& r = entry.second;
    if (!r.alive || (!model_version.empty() && r.model_version != model_version)) continue;
    scored.push_back({{!suspects_.count(r.name), RendezvousScore(client, r.name)}, r.name});
  }
  std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<std::string> out;
  for (auto& s : scored) out.push_back(std::move(s.second));
  return out;
}

std::string ReplicaView::RoutedVersion() const {
  std::set<std::string> versions;
  for (const auto& entry : replicas_)
    if (entry.second.alive) versions.insert(entry.second.model_version);
  return versions.size() > 1 ? RoutedModelVersion(Live()) : "";
}

bool ReplicaView::StatusesPending() const {
  dds_subscription_matched_status_t matched{};
  if (reader_ <= 0 || dds_get_subscription_matched_status(reader_, &matched) < 0) return false;
  size_t live = 0;
  for (const auto& entry : replicas_) live += entry.second.alive;
  return matched.current_count > live;
}

std::vector<ReplicaInfo> ReplicaView::Live() const {
  std::vector<ReplicaInfo> out;
  for (const auto& entry : replicas_)
    if (entry.second.alive) out.push_back(entry.second);
  return out;
}

std::string ReplicaView::Disagreement() const {
  std::set<std::string> versions, stores;
  std::string who;
  for (const auto& entry : replicas_) {
    const ReplicaInfo& r = entry.second;
    if (!r.alive) continue;
    versions.insert(r.model_version);
    stores.insert(r.store);
    who += (who.empty() ? "" : ", ") + r.name + " (model " + (r.model_version.empty() ? "?" : r.model_version) +
           ", store " + r.store + ")";
  }
  if (versions.size() <= 1 && stores.size() <= 1) return "";
  return std::string("the live replicas disagree on their ") +
         (versions.size() > 1 ? (stores.size() > 1 ? "model version and store" : "model version") : "store") + ": " +
         who +
         (versions.size() > 1 ? "; requests that name no model version go to model version " + RoutedVersion() +
                                    " (require another with ClientOptions::model_version)"
                              : std::string("; replies may differ with the replica that answers"));
}

}  // namespace cage::api::internal

namespace cage::api {

std::string RoutedModelVersion(const std::vector<ReplicaInfo>& live) {
  struct Count {
    size_t replicas = 0;
    int64_t newest_start = 0;
  };
  std::map<std::string, Count> by_version;
  for (const ReplicaInfo& r : live) {
    Count& c = by_version[r.model_version];
    ++c.replicas;
    c.newest_start = std::max(c.newest_start, r.started_unix_ms);
  }
  std::string best;
  const Count* top = nullptr;
  for (const auto& [version, c] : by_version) {  // ascending names: a later equal one wins the tie
    if (!top || c.replicas > top->replicas || (c.replicas == top->replicas && c.newest_start >= top->newest_start)) {
      best = version;
      top = &c;
    }
  }
  return best;
}

}  // namespace cage::api
