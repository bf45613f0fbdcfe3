// Replicas (internal to cage_api; docs/service.md, "Replicas"): several `cage serve` on one DDS
// domain, each publishing a ReplicaStatus (cage.idl) on the topic cage_status, and the clients'
// view of them.
//
// Server side, StatusPublisher: writes the replica's status every `period` and at once when its
// model version changes. The status topic is keyed on the replica name, transient-local (a
// client that starts later gets every live replica's last status at discovery) and has the
// service's 500 ms liveliness lease: a replica that dies or is stopped (SIGSTOP) shows as an
// instance that is no longer alive about half a second later; one that stops cleanly, at once.
//
// Client side, ReplicaView: the live replicas as the status reader shows them. A client sends
// each request to ONE replica, the first of Ranked(): the live replicas in rendezvous-hash order
// of (client id, replica name), so a client sticks to one replica while it lives, the clients
// spread over the replicas, and when a replica goes only its clients move. A replica that let a
// hedged request be answered by another is Suspect()ed (ranked last) until its next status.
//
//   ReplicaView view;  CAGE_RETURN_IF_ERROR(view.Init(participant));
//   view.Refresh();                       // cheap when nothing arrived
//   for (const std::string& r : view.Ranked(client_id, "")) ...
//
// Thread safety: none; the client serialises its calls.
#pragma once

#include <dds/dds.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "cage/api/client.h"
#include "cage/kg/status.h"

namespace cage::api::internal {

inline constexpr const char* kStatusTopic = "cage_status";

// "<host>-<pid>-<4 hex digits>" (the random part from the clock: identity only).
std::string DefaultReplicaName();

// What a replica says about itself (ReplicaStatus without the DDS types).
struct ReplicaState {
  std::string model_version, store, graph, store_error;
  uint64_t rank_requests = 0, explain_requests = 0, query_requests = 0, other_replicas_requests = 0;
};

class StatusPublisher {
 public:
  // Creates the status writer of `participant` and starts the thread that writes `state()`
  // every `period` (and within 100 ms of a change of its model version).
  static StatusOr<std::unique_ptr<StatusPublisher>> Start(dds_entity_t participant, std::string replica,
                                                          std::function<ReplicaState()> state,
                                                          std::chrono::milliseconds period);
  ~StatusPublisher();  // stops the thread (the writer goes with the participant)

 private:
  StatusPublisher() = default;
  void Run();
  void Write(const ReplicaState& s);

  dds_entity_t writer_ = 0;
  std::string replica_, host_;
  int64_t started_unix_ms_ = 0;
  std::function<ReplicaState()> state_;
  std::chrono::milliseconds period_{1000};
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

class ReplicaView {
 public:
  ReplicaView() = default;
  ~ReplicaView();
  ReplicaView(const ReplicaView&) = delete;
  ReplicaView& operator=(const ReplicaView&) = delete;
  // The status reader of `participant`, with a read condition and a guard condition (set when
  // a replica's liveliness changes) attached to each of `waitsets`: a call waiting for its
  // reply wakes when a replica comes, goes, or falls silent.
  Status Init(dds_entity_t participant, const std::vector<dds_entity_t>& waitsets);
  // The same for the waitset of a service made later (after Init).
  Status Attach(dds_entity_t waitset);
  dds_entity_t reader() const { return reader_; }

  // Takes what the reader has; true when the set of live replicas changed.
  bool Refresh();
  // True once any replica's status was seen (servers without it, or the first moments of a
  // client, are routed as before: any server answers).
  bool seen_any() const { return seen_any_; }
  // When a replica last came alive (or was first seen); statuses arrive one by one.
  std::chrono::steady_clock::time_point last_arrival() const { return last_arrival_; }
  // True while the reader has matched more status writers than it has live replicas: a
  // replica was discovered but its (transient-local) status has not been read yet.
  bool StatusesPending() const;
  bool Alive(const std::string& name) const;
  // The live replicas serving `model_version` ("" = any), in rendezvous order for `client`,
  // suspects last.
  std::vector<std::string> Ranked(uint64_t client, const std::string& model_version) const;
  void Suspect(const std::string& name) { suspects_.insert(name); }
  std::vector<ReplicaInfo> Live() const;
  // "" when the live replicas agree on model version and store; else a sentence naming them
  // (and the version requests naming none go to).
  std::string Disagreement() const;
  // The version requests that name none are routed to: RoutedModelVersion of the live
  // replicas when they disagree, else "" (any).
  std::string RoutedVersion() const;

 private:
  struct LivelinessEvent {
    dds_instance_handle_t writer;
    bool alive;
  };
  static void OnLivelinessChanged(dds_entity_t reader, const dds_liveliness_changed_status_t status, void* arg);

  dds_entity_t reader_ = 0, wake_ = 0;
  std::mutex events_mu_;  // guards events_ (written by Cyclone's listener thread)
  std::vector<LivelinessEvent> events_;
  std::map<std::string, dds_instance_handle_t> writer_of_;  // the status writer of each replica
  bool seen_any_ = false;
  std::chrono::steady_clock::time_point last_arrival_{};
  std::map<std::string, ReplicaInfo> replicas_;  // by name; alive or not
  std::set<std::string> suspects_;
};

// The rendezvous score of `replica` for `client` (highest first).
uint64_t RendezvousScore(uint64_t client, const std::string& replica);

}  // namespace cage::api::internal
