// The CAGE client: per service a request writer and a reply reader in this client's own reply
// partition (reply_routes.h: DDS delivers it only this client's replies); a call writes one
// request and waits on a waitset (reply data, or the reply reader's liveliness / matched status) until its deadline. A server whose
// liveliness lapsed but that has not left is "not answering" — lost only when it has left or
// its process is seen gone (peer_process.h). With replicas (replicas.h), a call is written for
// one live replica, moved to the next when that one's liveliness is lost, and hedged to a second
// one when its reply is late; the first reply wins.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cinttypes>
#include <chrono>
#include <mutex>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <thread>

#include "cage/api/client.h"
#include "cage/kg/input.h"
#include "dds_util.h"
#include "peer_process.h"
#include "replicas.h"
#include "reply_routes.h"
#include "teach_internal.h"
#include "wire.h"

namespace cage::api {

using internal::DdsError;
using Clock = std::chrono::steady_clock;

namespace {

// A client id unique across processes and clients: pid, a process-wide counter and a random
// draw seeded from the clock (identity only; nothing computed depends on it). Its reply slot
// (the id modulo REPLY_SLOTS) is the process's pid spread by a multiplier plus the counter, so
// the clients of one process never share a slot (up to REPLY_SLOTS of them) and those of
// different processes rarely do.
uint64_t NewClientId() {
  static std::atomic<uint32_t> counter{0};
  const uint64_t pid = static_cast<uint64_t>(getpid());
  std::mt19937_64 rng(static_cast<uint64_t>(Clock::now().time_since_epoch().count()) ^ (pid << 20));
  const uint64_t slot = (pid * 2654435761ULL + ++counter) % cage_idl_REPLY_SLOTS;
  const uint64_t id = (rng() / cage_idl_REPLY_SLOTS) * cage_idl_REPLY_SLOTS + slot;
  return id == 0 ? cage_idl_REPLY_SLOTS : id;  // 0 is no client; REPLY_SLOTS has slot 0 too
}

// The reply handler of a call: the reply's status, then its body converted into *out.
template <typename Reply, typename Out>
auto TakeInto(Out* out) {
  return [out](const Reply& reply) -> Status {
    CAGE_RETURN_IF_ERROR(internal::FromWire(reply.status));
    CAGE_ASSIGN_OR_RETURN(*out, internal::FromWire(reply));
    return Status::Ok();
  };
}

int64_t RemainingNs(Clock::time_point deadline) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now()).count();
}

}  // namespace

class Client::Impl {
 public:
  explicit Impl(ClientOptions options) : options_(std::move(options)), id_(NewClientId()) {}

  struct Service {
    const char* name = "";
    dds_entity_t writer = 0, reader = 0, waitset = 0;
    // Set by the first reply: the server has then matched this client's request writer and
    // reply reader both ways. Until then (and again whenever another server is matched, seen
    // as a change of the matched totals) a request or its reply can be lost to one-sided
    // discovery, and Call re-sends the request.
    bool confirmed = false;
    uint32_t confirmed_writer_matches = 0, confirmed_reader_matches = 0;
    uint64_t last_answered = 0;  // the request id of the last reply delivered
    // Replicas: a request writer per replica, in that replica's partition (dds_util.h), so that
    // the other replicas are not even sent the request.
    dds_entity_t request_topic = 0;
    std::map<std::string, dds_entity_t> replica_writers{};
    // Whether a late call is hedged (ClientOptions::hedge_after): rank and explain, short and
    // cheap, are; a graph query (up to seconds of work) moves only when its replica is lost.
    bool hedged = false;
  };

  Status Init();
  // The server's own validation, or (validate_before_sending = false) only what the IDL
  // bounds cannot carry: an oversized request could not even be written.
  Status CheckBeforeSending(const embeddings::RankRequest& request) const {
    if (options_.validate_before_sending) {
      Status s = embeddings::ValidateRankRequest(request);
      if (!s.ok()) return s;
    }
    return internal::CheckWireBounds(request);
  }
  Status WaitMatched(const Service& svc, Clock::time_point deadline);
  bool Matched(const Service& svc) const;
  bool Confirmed(const Service& svc) const;
  void Confirm(Service& svc);
  // The processes of the servers `svc`'s reply reader is matched with (peer_process.h).
  std::vector<internal::PeerProcess> ServerProcesses(const Service& svc);
  // How a matched but silent server looks: kUnavailable when every process behind it is
  // gone, else kDeadlineExceeded "<prefix>: the CAGE server is not answering ..." (silent for
  // at least `silent_ms`, when >= 0).
  Status NotAnswering(const Service& svc, const std::string& prefix, int64_t silent_ms);
  // Writes `request` (to the replica this client routes to, see replicas.h) and waits for the
  // reply with `request_id`; `take` copies it out. Any service's call goes through here: a
  // request type needs only its `replica` field (cage.idl) to be routed.
  template <typename Reply, typename Request, typename Take>
  Status Call(Service& svc, Request* request, uint64_t request_id, std::chrono::milliseconds timeout, Take take);
  // The live replicas a call may go to, best first (empty: no status seen, any server answers);
  // with ClientOptions::model_version, only those serving it, waiting for statuses until
  // `deadline` (kFailedPrecondition when none does).
  StatusOr<std::vector<std::string>> RouteFor(Clock::time_point start, Clock::time_point deadline);
  // Reads the replicas' statuses; warns once when the live ones disagree.
  void RefreshReplicas();
  // The writer for a request to `replica`: its partition's once that one is matched, else the
  // default partition's (every replica reads it and ignores what is not its own).
  dds_entity_t WriterFor(Service& svc, const std::string& replica);

  StatusOr<Service> MakeTeachService() {
    return MakeService<cage_idl_TeachReply>("teach", &cage_idl_TeachRequest_desc, internal::kTeachRequestTopic,
                                            &cage_idl_TeachReply_desc, internal::kTeachReplyTopic);
  }

  ClientOptions options_;
  uint64_t id_;
  internal::Participant participant_;
  Service rank_{"rank"}, explain_{"explain"}, query_{"graph query"};
  // The teach service: made by the first Teach call, never by Connect (a robot identity may
  // not create its topics under DDS Security); a permission refusal, once seen, is kept.
  Service teach_{"teach"};
  bool teach_made_ = false;
  Status teach_error_;
  uint64_t teach_ids_ = 0;  // Teach's own teach ids when the caller gives none
  dds_entity_t participants_ = 0;  // DCPSParticipant reader, made when a server falls silent
  std::mutex call_mu_;
  uint64_t next_request_ = 0;
  ClientStats stats_;
  internal::ReplicaView replicas_;
  std::string warned_disagreement_;  // the disagreement last warned about
  bool route_settled_ = false;       // the replica view was given time to fill before a first route
  std::string last_replica_;

 private:
  template <typename Reply>
  StatusOr<Service> MakeService(const char* name, const dds_topic_descriptor_t* rq_desc, const char* rq_name,
                                const dds_topic_descriptor_t* rr_desc, const char* rr_name);
};

template <typename Reply>
StatusOr<Client::Impl::Service> Client::Impl::MakeService(const char* name, const dds_topic_descriptor_t* rq_desc,
                                                          const char* rq_name, const dds_topic_descriptor_t* rr_desc,
                                                          const char* rr_name) {
  const dds_entity_t p = participant_.get();
  Service svc;
  svc.name = name;
  CAGE_ASSIGN_OR_RETURN(const internal::ServiceTopics topics,
                        internal::CreateServiceTopics(p, rq_desc, rq_name, rr_desc, rr_name));
  const dds_entity_t rr_topic = topics.reply;
  svc.request_topic = topics.request;
  CAGE_ASSIGN_OR_RETURN(svc.writer, internal::CreateServiceWriter(p, topics.request, rq_name, internal::kRequestDepth));
  // The reply reader is in this client's reply partition (reply_routes.h): DDS delivers it only
  // the replies the server writes there, this client's; under DDS Security its role may read
  // no other client's partition (its grant names "cage-reply-<role>.*").
  {
    auto sub_qos = internal::Qos(dds_create_qos());
    const std::string partition = internal::ReplyPartition(
        options_.dds.security.enabled() ? options_.dds.security.role : std::string(), id_);
    const char* partitions[] = {partition.c_str()};
    dds_qset_partition(sub_qos.get(), 1, partitions);
    const dds_entity_t subscriber = dds_create_subscriber(p, sub_qos.get(), nullptr);
    if (subscriber < 0) return DdsError("dds_create_subscriber " + partition, subscriber);
    CAGE_ASSIGN_OR_RETURN(svc.reader, internal::CreateServiceReader(subscriber, rr_topic, rr_name, internal::kReplyDepth));
  }
  dds_return_t rc = dds_set_status_mask(svc.reader, DDS_LIVELINESS_CHANGED_STATUS | DDS_SUBSCRIPTION_MATCHED_STATUS);
  if (rc < 0) return DdsError("dds_set_status_mask", rc);
  rc = dds_set_status_mask(svc.writer, DDS_PUBLICATION_MATCHED_STATUS);
  if (rc < 0) return DdsError("dds_set_status_mask", rc);
  svc.waitset = dds_create_waitset(p);
  if (svc.waitset < 0) return DdsError("dds_create_waitset", svc.waitset);
  // Data (the read condition) and the reader's / writer's status changes wake the waitset.
  CAGE_RETURN_IF_ERROR(internal::AttachReadCondition(svc.waitset, svc.reader, static_cast<dds_attach_t>(svc.reader)));
  for (dds_entity_t e : {svc.reader, svc.writer}) {
    rc = dds_waitset_attach(svc.waitset, e, static_cast<dds_attach_t>(e));
    if (rc < 0) return DdsError("dds_waitset_attach", rc);
  }
  return svc;
}

Status Client::Impl::Init() {
  CAGE_ASSIGN_OR_RETURN(participant_, internal::Participant::Create(options_.dds));
  CAGE_ASSIGN_OR_RETURN(rank_, MakeService<cage_idl_RankReply>("rank", &cage_idl_RankRequest_desc,
                                                               internal::kRankRequestTopic, &cage_idl_RankReply_desc,
                                                               internal::kRankReplyTopic));
  CAGE_ASSIGN_OR_RETURN(explain_, MakeService<cage_idl_ExplainReply>(
                                      "explain", &cage_idl_ExplainRequest_desc, internal::kExplainRequestTopic,
                                      &cage_idl_ExplainReply_desc, internal::kExplainReplyTopic));
  CAGE_ASSIGN_OR_RETURN(query_, MakeService<cage_idl_GraphQueryReply>(
                                    "graph query", &cage_idl_GraphQueryRequest_desc, internal::kQueryRequestTopic,
                                    &cage_idl_GraphQueryReply_desc, internal::kQueryReplyTopic));
  rank_.hedged = explain_.hedged = true;
  return replicas_.Init(participant_.get(), {rank_.waitset, explain_.waitset, query_.waitset});
}

bool Client::Impl::Matched(const Service& svc) const {
  dds_publication_matched_status_t pm{};
  dds_subscription_matched_status_t sm{};
  dds_liveliness_changed_status_t lc{};
  if (dds_get_publication_matched_status(svc.writer, &pm) < 0) return false;
  if (dds_get_subscription_matched_status(svc.reader, &sm) < 0) return false;
  if (dds_get_liveliness_changed_status(svc.reader, &lc) < 0) return false;
  return pm.current_count > 0 && sm.current_count > 0 && lc.alive_count > 0;
}

std::vector<internal::PeerProcess> Client::Impl::ServerProcesses(const Service& svc) {
  if (participants_ <= 0) participants_ = internal::MakeParticipantReader(participant_.get());
  return internal::ProcessesOfMatchedWriters(svc.reader, participants_);
}

Status Client::Impl::NotAnswering(const Service& svc, const std::string& prefix, int64_t silent_ms) {
  const std::vector<internal::PeerProcess> peers = ServerProcesses(svc);
  const bool gone = !peers.empty() && std::all_of(peers.begin(), peers.end(), [](const internal::PeerProcess& p) {
    return p.state == internal::PeerProcess::State::kGone;
  });
  if (gone) return UnavailableError(prefix + ": the CAGE server was lost: its " + peers.front().Describe());
  char silent[64] = "";
  if (silent_ms >= 0) std::snprintf(silent, sizeof silent, " for at least %.1f s", static_cast<double>(silent_ms) / 1000.0);
  return DeadlineExceededError(prefix + ": the CAGE server is not answering: it has not left DDS domain " +
                               std::to_string(options_.dds.domain) + " but has shown no sign of life" + silent + " (" +
                               (peers.empty() ? std::string("its process cannot be looked at from here")
                                              : peers.front().Describe()) + ")");
}

void Client::Impl::RefreshReplicas() {
  replicas_.Refresh();
  // Once per client and disagreement (a one-shot `cage rank` warns on every run).
  const std::string disagreement = replicas_.Disagreement();
  if (disagreement.empty() || disagreement == warned_disagreement_) return;
  warned_disagreement_ = disagreement;
  spdlog::warn("CAGE client {:016x} on DDS domain {}: {}", id_, options_.dds.domain, disagreement);
}

StatusOr<std::vector<std::string>> Client::Impl::RouteFor(Clock::time_point start, Clock::time_point deadline) {
  RefreshReplicas();
  const std::string& version = options_.model_version;
  if (version.empty() && !route_settled_) {
    // A first call routed on a partial view would go to whichever replica's status came first
    // (or to any server before any status): with replicas on different models, a one-shot
    // client got each model half of the time. Replicas are discovered and their statuses
    // arrive one by one (the matched count of the request topic lags too: counting it let 1 run
    // in 100 route on half the view): wait until one came, none for kSettle, and every status
    // writer the reader matched has delivered (under load a second replica's status came more
    // than kSettle after the first) — at most kSettleMax and a quarter of the call's timeout.
    constexpr auto kSettle = std::chrono::milliseconds(100), kSettleMax = std::chrono::milliseconds(600);
    const Clock::time_point until = std::min({deadline, start + (deadline - start) / 4, Clock::now() + kSettleMax});
    while (Clock::now() < until && !(replicas_.seen_any() && Clock::now() - replicas_.last_arrival() >= kSettle &&
                                     !replicas_.StatusesPending())) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      RefreshReplicas();
    }
    route_settled_ = true;
  }
  while (true) {
    std::vector<std::string> order = replicas_.Ranked(id_, version);
    if (!order.empty() || version.empty()) return order;
    const std::vector<ReplicaInfo> live = replicas_.Live();
    // Statuses arrive one by one: the replica serving it may be the next; none came for 300 ms.
    const bool settled = Clock::now() - replicas_.last_arrival() >= std::chrono::milliseconds(300);
    if (!live.empty() && (settled || RemainingNs(deadline) <= 0)) {
      std::string serving;
      for (const ReplicaInfo& r : live) serving += (serving.empty() ? "" : ", ") + r.name + " serves " + r.model_version;
      return FailedPreconditionError("no live CAGE replica on DDS domain " + std::to_string(options_.dds.domain) +
                                     " serves model version " + version + " (" + serving + ")");
    }
    if (RemainingNs(deadline) <= 0) {
      return FailedPreconditionError("no CAGE replica status seen on DDS domain " + std::to_string(options_.dds.domain) +
                                     " before the deadline: cannot tell which replica serves model version " + version);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    RefreshReplicas();
  }
}

dds_entity_t Client::Impl::WriterFor(Service& svc, const std::string& replica) {
  if (replica.empty()) return svc.writer;
  auto it = svc.replica_writers.find(replica);
  if (it == svc.replica_writers.end()) {
    // Made now, used from the next request on (once matched); writers of replicas that are
    // gone are deleted when there are many.
    if (svc.replica_writers.size() >= 32) {
      for (auto w = svc.replica_writers.begin(); w != svc.replica_writers.end();) {
        if (replicas_.Alive(w->first)) {
          ++w;
          continue;
        }
        dds_delete(dds_get_parent(w->second));  // its publisher, and so the writer
        w = svc.replica_writers.erase(w);
      }
    }
    auto pub_qos = internal::Qos(dds_create_qos());
    const std::string partition = internal::kReplicaPartitionPrefix + replica;
    const char* partitions[] = {partition.c_str()};
    dds_qset_partition(pub_qos.get(), 1, partitions);
    const dds_entity_t publisher = dds_create_publisher(participant_.get(), pub_qos.get(), nullptr);
    if (publisher < 0) return svc.writer;
    auto qos = internal::ServiceQos(internal::kRequestDepth);
    const dds_entity_t writer = dds_create_writer(publisher, svc.request_topic, qos.get(), nullptr);
    if (writer < 0) {
      dds_delete(publisher);
      return svc.writer;
    }
    svc.replica_writers.emplace(replica, writer);
    return svc.writer;
  }
  dds_publication_matched_status_t pm{};
  if (dds_get_publication_matched_status(it->second, &pm) >= 0 && pm.current_count > 0) return it->second;
  return svc.writer;
}

Status Client::Impl::WaitMatched(const Service& svc, Clock::time_point deadline) {
  while (!Matched(svc)) {
    const int64_t left = RemainingNs(deadline);
    if (left <= 0) {
      dds_publication_matched_status_t pm{};
      dds_subscription_matched_status_t sm{};
      dds_get_publication_matched_status(svc.writer, &pm);
      dds_get_subscription_matched_status(svc.reader, &sm);
      if (pm.current_count > 0 && sm.current_count > 0)  // known, but not alive
        return NotAnswering(svc, "the " + std::string(svc.name) + " request was not sent", -1);
      // Nothing discovered. A stopped process holding a slot of the domain may be the server,
      // stopped before this client started (it cannot answer discovery): say so.
      const std::string none = "no CAGE server answers " + std::string(svc.name) + " requests on DDS domain " +
                               std::to_string(options_.dds.domain);
      for (const internal::PeerProcess& p : internal::ProcessesHoldingSlots(options_.dds.domain)) {
        if (p.state != internal::PeerProcess::State::kStopped) continue;
        return DeadlineExceededError(none + ", and " + p.Describe() + " while holding a participant slot of the " +
                                     "domain: if it is the CAGE server, the server is not answering (alive but stopped)");
      }
      return UnavailableError(none + " (is `cage serve` running there?)");
    }
    // Wakes on any matched/liveliness change (or a replica status, taken here so that it does
    // not wake the wait again); the timeout bounds the wait.
    (void)dds_waitset_wait(svc.waitset, nullptr, 0, std::min<int64_t>(left, DDS_MSECS(50)));
    RefreshReplicas();
  }
  return Status::Ok();
}

template <typename Reply, typename Request, typename Take>
Status Client::Impl::Call(Service& svc, Request* request, uint64_t request_id, std::chrono::milliseconds timeout,
                          Take take) {
  const Clock::time_point start = Clock::now();
  const Clock::time_point deadline = start + timeout;
  CAGE_RETURN_IF_ERROR(WaitMatched(svc, deadline));
  CAGE_ASSIGN_OR_RETURN(const std::vector<std::string> order, RouteFor(start, deadline));
  ++stats_.calls;
  // Where the request went: `current` is the replica it is for now ("" = any server).
  std::set<std::string> sent;
  std::string current = order.empty() ? "" : order.front();
  const std::string first = current;
  auto send = [&](const std::string& replica) {
    internal::CopyBounded(replica, request->replica);
    sent.insert(replica);
    return dds_write(WriterFor(svc, replica), request);
  };
  // The best live replica not yet asked.
  auto untried = [&]() -> std::optional<std::string> {
    for (std::string& r : replicas_.Ranked(id_, options_.model_version))
      if (!sent.count(r)) return std::move(r);
    return std::nullopt;
  };
  const dds_return_t rc = send(current);
  if (rc < 0) return DdsError(std::string("sending the ") + svc.name + " request", rc);
  // Discovery is two one-sided matches per direction: this client may already see the
  // server's reader and writer while the server has not yet matched this client's writer (the
  // request is dropped) or reader (the reply goes nowhere), both volatile. Every request is
  // idempotent (the same request id gives the same reply), so until a first reply confirms the
  // pairing the request is written again with growing gaps; duplicate replies are dropped.
  auto resend_gap = options_.first_resend_after;
  Clock::time_point next_resend = Clock::time_point::max();
  if (resend_gap.count() > 0 && !Confirmed(svc)) next_resend = Clock::now() + resend_gap;
  // Hedging (replicas only): a second replica after hedge_after, every other one after 2x (two
  // replicas lost at once: the second one asked may be dead too).
  const auto hedge = options_.hedge_after;
  int hedge_step = 0;
  Clock::time_point hedge_at = Clock::time_point::max();
  if (hedge.count() > 0 && svc.hedged && !current.empty()) hedge_at = start + hedge;
  bool silent = false;                // the server's liveliness was seen lapsed ...
  Clock::time_point silent_since{};  // ... since then
  while (true) {
    // Data first: a reply delivered just before the server left must not read as "lost".
    constexpr int kBatch = 8;
    void* samples[kBatch] = {nullptr};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(svc.reader, samples, infos, kBatch, kBatch);
    bool got = false;
    Status status;
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const auto& reply = *static_cast<const Reply*>(samples[i]);
      ++stats_.replies_received;
      if (reply.client != id_) {  // another client of this reply slot
        ++stats_.foreign_replies_seen;
        continue;
      }
      if (reply.request_id != request_id || got) {
        // The first reply is the one delivered: a second replica's answer is dropped here.
        if (got || reply.request_id == svc.last_answered) ++stats_.late_replies_dropped;
        else ++stats_.stale_replies_dropped;
        continue;
      }
      got = true;
      last_replica_ = reply.replica;
      status = take(reply);
    }
    if (n > 0) dds_return_loan(svc.reader, samples, n);
    if (got) {
      Confirm(svc);
      svc.last_answered = request_id;
      // Hedged and answered by another: the first is slow or gone; its next status clears it.
      if (!first.empty() && last_replica_ != first) replicas_.Suspect(first);
      return status;
    }
    if (n == kBatch) continue;

    const Clock::time_point now = Clock::now();
    RefreshReplicas();
    // Fail-over: the replica asked has lost its liveliness (killed, stopped, left): ask the
    // next live one at once (or, all asked, the best live one again).
    if (!current.empty() && !replicas_.Alive(current)) {
      std::optional<std::string> next = untried();
      if (!next) {
        const std::vector<std::string> live = replicas_.Ranked(id_, options_.model_version);
        if (!live.empty()) next = live.front();
      }
      if (next && send(*next) >= 0) {
        ++stats_.failovers;
        current = *next;
      }
    }
    if (now >= hedge_at) {
      // First the best replica not yet asked; then every replica (the default partition: one
      // asked may be a restarted replica whose partition reader is not matched yet).
      std::optional<std::string> next = untried();
      if (hedge_step > 0) next = std::string();
      if (next && send(*next) >= 0) ++stats_.hedges;
      hedge_at = hedge_step == 0 ? start + 2 * hedge : Clock::time_point::max();
      ++hedge_step;
    }

    dds_subscription_matched_status_t sm{};
    dds_liveliness_changed_status_t lc{};
    dds_publication_matched_status_t pm{};
    dds_get_subscription_matched_status(svc.reader, &sm);
    dds_get_liveliness_changed_status(svc.reader, &lc);
    dds_get_publication_matched_status(svc.writer, &pm);
    if (sm.current_count == 0 || pm.current_count == 0) {  // it left (or its participant's lease ended)
      return UnavailableError(std::string("the CAGE server was lost while waiting for the ") + svc.name + " reply");
    }
    // The time actually waited (a lost server is reported before the timeout).
    const std::string prefix = "no " + std::string(svc.name) + " reply after " +
                               std::to_string(std::chrono::duration_cast<std::chrono::milliseconds>(now - start).count()) +
                               " ms (timeout " + std::to_string(timeout.count()) + " ms)";
    if (lc.alive_count == 0) {
      // Silent but still there: stopped, hung or killed — lost only if its process is seen
      // gone; otherwise wait on (it may come back) and say "not answering" at the deadline.
      if (!silent) silent_since = now;
      silent = true;
      const int64_t silent_ms = std::chrono::duration_cast<std::chrono::milliseconds>(now - silent_since).count();
      Status s = NotAnswering(svc, prefix, silent_ms);
      if (s.code() == StatusCode::kUnavailable) return s;
      if (RemainingNs(deadline) <= 0) return s;
    } else {
      silent = false;
    }
    const int64_t left = RemainingNs(deadline);
    if (left <= 0) return DeadlineExceededError(prefix + " (the server is alive: busy?)");
    // A server matched during the call (a replica started or restarted) may have missed the
    // request as the first one did: re-send as for a first call.
    if (next_resend == Clock::time_point::max() && options_.first_resend_after.count() > 0 && !Confirmed(svc)) {
      resend_gap = options_.first_resend_after;
      next_resend = now + resend_gap;
    }
    if (now >= next_resend) {
      if (send(current) >= 0) ++stats_.resends;
      resend_gap = std::min(2 * resend_gap, std::chrono::milliseconds(1000));
      next_resend = now + resend_gap;
    }
    const Clock::time_point wake = std::min(next_resend, hedge_at);
    const int64_t to_wake = wake == Clock::time_point::max()
                                ? left
                                : std::chrono::duration_cast<std::chrono::nanoseconds>(wake - now).count();
    // While the server is silent, look at its process again every 100 ms.
    const int64_t wait = std::max<int64_t>(0, std::min(left, to_wake));
    (void)dds_waitset_wait(svc.waitset, nullptr, 0, silent ? std::min<int64_t>(wait, DDS_MSECS(100)) : wait);
  }
}

bool Client::Impl::Confirmed(const Service& svc) const {
  if (!svc.confirmed) return false;
  dds_publication_matched_status_t pm{};
  dds_subscription_matched_status_t sm{};
  if (dds_get_publication_matched_status(svc.writer, &pm) < 0) return false;
  if (dds_get_subscription_matched_status(svc.reader, &sm) < 0) return false;
  return pm.total_count == svc.confirmed_writer_matches && sm.total_count == svc.confirmed_reader_matches;
}

void Client::Impl::Confirm(Service& svc) {
  dds_publication_matched_status_t pm{};
  dds_subscription_matched_status_t sm{};
  if (dds_get_publication_matched_status(svc.writer, &pm) < 0) return;
  if (dds_get_subscription_matched_status(svc.reader, &sm) < 0) return;
  svc.confirmed = true;
  svc.confirmed_writer_matches = pm.total_count;
  svc.confirmed_reader_matches = sm.total_count;
}

StatusOr<std::unique_ptr<Client>> Client::Connect(const ClientOptions& options) {
  auto impl = std::make_unique<Impl>(options);
  CAGE_RETURN_IF_ERROR(impl->Init());
  return std::unique_ptr<Client>(new Client(std::move(impl)));
}

Client::Client(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Client::~Client() = default;

Status Client::WaitForServer(std::chrono::milliseconds timeout) {
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  const Clock::time_point deadline = Clock::now() + timeout;
  for (const Impl::Service* svc : {&impl_->rank_, &impl_->explain_, &impl_->query_}) {
    CAGE_RETURN_IF_ERROR(impl_->WaitMatched(*svc, deadline));
  }
  return Status::Ok();
}

bool Client::ServerAvailable() const {
  return impl_->Matched(impl_->rank_) && impl_->Matched(impl_->explain_) && impl_->Matched(impl_->query_);
}

StatusOr<embeddings::RankReply> Client::Rank(const embeddings::RankRequest& request, std::chrono::milliseconds timeout) {
  return CallRank(request, 0, "", timeout);
}

StatusOr<embeddings::RankReply> Client::Ask(const embeddings::RankRequest& request,
                                            const embeddings::LabelQueryOptions& options,
                                            std::chrono::milliseconds timeout) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  return CallRank(request, static_cast<uint32_t>(options.count), embeddings::LabelCriterionName(options.criterion),
                  timeout);
}

StatusOr<embeddings::RankReply> Client::CallRank(const embeddings::RankRequest& request, uint32_t ask_count,
                                                 std::string_view ask_criterion, std::chrono::milliseconds timeout) {
  CAGE_RETURN_IF_ERROR(impl_->CheckBeforeSending(request));
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  cage_idl_RankRequest sample{};
  sample.client = impl_->id_;
  sample.request_id = ++impl_->next_request_;
  internal::RankBodyWire body(request);
  sample.body = body.body();
  sample.ask_count = ask_count;
  internal::CopyBounded(std::string(ask_criterion), sample.ask_criterion);
  embeddings::RankReply out;
  CAGE_RETURN_IF_ERROR(impl_->Call<cage_idl_RankReply>(impl_->rank_, &sample, sample.request_id, timeout,
                                 TakeInto<cage_idl_RankReply>(&out)));
  return out;
}

StatusOr<embeddings::ExplainReply> Client::Explain(const embeddings::RankRequest& request, std::string_view grasp_id,
                                                  std::chrono::milliseconds timeout) {
  return Explain(request, grasp_id, {}, timeout);
}

StatusOr<embeddings::ExplainReply> Client::Explain(const embeddings::RankRequest& request, std::string_view grasp_id,
                                                  std::string_view versus_id, std::chrono::milliseconds timeout) {
  CAGE_RETURN_IF_ERROR(impl_->CheckBeforeSending(request));
  // As the server words them (internal::TakeExplainRequest).
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(grasp_id, "grasp_id", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(versus_id, "versus_id", false));
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  cage_idl_ExplainRequest sample{};
  sample.client = impl_->id_;
  sample.request_id = ++impl_->next_request_;
  internal::RankBodyWire body(request);
  sample.body = body.body();
  internal::CopyBounded(std::string(grasp_id), sample.grasp_id);
  internal::CopyBounded(std::string(versus_id), sample.versus_id);
  embeddings::ExplainReply out;
  CAGE_RETURN_IF_ERROR(impl_->Call<cage_idl_ExplainReply>(impl_->explain_, &sample, sample.request_id, timeout,
                                 TakeInto<cage_idl_ExplainReply>(&out)));
  return out;
}

StatusOr<kg::QueryResult> Client::Query(std::string_view pattern, size_t limit, std::chrono::milliseconds timeout) {
  if (pattern.size() > kg::QueryLimits::kMaxText) {
    return OutOfRangeError("pattern: " + std::to_string(pattern.size()) + " bytes, at most " +
                           std::to_string(kg::QueryLimits::kMaxText) + " allowed");
  }
  // What the wire cannot carry as written (a NUL ends a DDS string): the parser's own error.
  if (kg::FindBadText(pattern)) return kg::ParseQuery(pattern).status();
  if (limit > kg::QueryLimits::kMaxRows) limit = kg::QueryLimits::kMaxRows;
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  cage_idl_GraphQueryRequest sample{};
  sample.client = impl_->id_;
  sample.request_id = ++impl_->next_request_;
  internal::CopyBounded(std::string(pattern), sample.pattern);
  sample.limit = static_cast<uint32_t>(limit);
  // The server stops the query at 90% of this call's timeout, so that its error reply
  // (deadline_exceeded, naming the bound) still arrives before the call gives up.
  sample.timeout_ms = static_cast<uint32_t>(std::clamp<int64_t>(timeout.count() * 9 / 10, 1, UINT32_MAX));
  kg::QueryResult out;
  CAGE_RETURN_IF_ERROR(impl_->Call<cage_idl_GraphQueryReply>(impl_->query_, &sample, sample.request_id, timeout,
                                 TakeInto<cage_idl_GraphQueryReply>(&out)));
  return out;
}

std::vector<ReplicaInfo> Client::Replicas(std::chrono::milliseconds settle) {
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  // Statuses come at discovery (transient-local): wait for a first, then a little for the rest.
  const Clock::time_point deadline = Clock::now() + settle;
  Clock::time_point enough = Clock::time_point::max();
  while (true) {
    impl_->RefreshReplicas();
    const Clock::time_point now = Clock::now();
    if (impl_->replicas_.seen_any() && enough == Clock::time_point::max()) enough = now + std::chrono::milliseconds(300);
    if (now >= deadline || (now >= enough && !impl_->replicas_.StatusesPending())) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return impl_->replicas_.Live();
}

std::string Client::last_replica() const {
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  return impl_->last_replica_;
}

uint64_t Client::id() const { return impl_->id_; }
ClientStats Client::stats() const { return impl_->stats_; }

// ---- Teach (docs/service.md, "Teach") ------------------------------------------------------------

StatusOr<TeachAck> Client::Teach(const TeachRequest& request, std::chrono::milliseconds timeout) {
  std::lock_guard<std::mutex> lock(impl_->call_mu_);
  TeachRequest r = request;
  if (r.teach_id.empty()) {
    char id[48];
    std::snprintf(id, sizeof id, "%016" PRIx64 "-%" PRIu64, impl_->id_, ++impl_->teach_ids_);
    r.teach_id = id;
  }
  CAGE_RETURN_IF_ERROR(ValidateTeachRequest(r));
  if (!impl_->teach_made_ && impl_->teach_error_.ok()) {
    auto made = impl_->MakeTeachService();
    if (!made.ok()) {
      // Refused credentials do not change while the client lives: kept. Other DDS failures
      // are returned, and the next call tries again.
      if (made.status().code() != StatusCode::kPermissionDenied) return made.status();
      impl_->teach_error_ = PermissionDeniedError("this identity may not teach (DDS Security grants the teach "
                                                  "service to the operator role only): " + made.status().message());
    } else {
      impl_->teach_ = *made;
      impl_->teach_made_ = true;
      // Routed like the other services (replicas.h); not hedged (Service::hedged): a teach is
      // retried on another replica only when the one asked is lost, and its teach_id makes
      // that retry write at most once (over a store the replicas share).
      CAGE_RETURN_IF_ERROR(impl_->replicas_.Attach(impl_->teach_.waitset));
    }
  }
  if (!impl_->teach_error_.ok()) return impl_->teach_error_;
  cage_idl_TeachRequest sample;
  const uint64_t request_id = ++impl_->next_request_;
  internal::ToWire(impl_->id_, request_id, r, &sample);
  TeachAck out;
  CAGE_RETURN_IF_ERROR(impl_->Call<cage_idl_TeachReply>(impl_->teach_, &sample, request_id, timeout,
                                                        [&out](const cage_idl_TeachReply& reply) -> Status {
                                                          CAGE_RETURN_IF_ERROR(internal::FromWire(reply.status));
                                                          out = internal::FromWire(reply);
                                                          return Status::Ok();
                                                        }));
  return out;
}

}  // namespace cage::api
