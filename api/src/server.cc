// The CAGE server: two threads, each waiting on its request readers and a stop guard — one for
// rank and explain, one for graph queries, so that a query (bounded, but up to seconds) never
// delays a rank request. Each takes requests with loans and writes exactly one reply per
// request (an error reply on failure). Stop sets a flag every running query checks inside its
// join loop, so both threads return within milliseconds. Rank and explain requests go to the
// backend as they arrived: validating them is the backend's part of the contract (service.h),
// so each request is checked once. Nothing the server keeps grows with the client ids it is
// sent: requests have no key, replies are keyed on one of REPLY_SLOTS slots (cage.idl), and
// each thread remembers a bounded table of ids for its statistics (client_table.h).
// Replicas (replicas.h): the server publishes its status under its replica name, reads requests
// in the default partition and in its own (`cage-replica-<name>`), drops those addressed to
// another replica, and names itself in every reply.
#include <spdlog/spdlog.h>

#include <atomic>
#include <algorithm>
#include <chrono>
#include <cctype>
#include <cinttypes>
#include <cstring>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <unordered_set>

#include "cage/api/service.h"
#include "client_table.h"
#include "dds_util.h"
#include "replicas.h"
#include "reply_routes.h"
#include "teach_internal.h"
#include "wire.h"

namespace cage::api {

using internal::DdsError;
using internal::Entity;

std::string ServerStats::ToString() const {
  char buf[400];
  std::snprintf(buf, sizeof buf,
                "%zu rank, %zu explain, %zu graph-query, %zu teach requests from %zu client ids (%zu remembered); "
                "%zu error replies, %zu rejected contexts; %zu requests for other replicas ignored; %.3f s busy",
                rank_requests, explain_requests, query_requests, teach_requests, clients_seen, clients_active, error_replies,
                rejected, other_replicas_requests, busy_seconds);
  return buf;
}

class Server::Impl {
 public:
  Impl(const ServiceBackend& backend, ServerOptions options) : backend_(backend), options_(std::move(options)) {
    replica_ = options_.replica_name.empty() ? internal::DefaultReplicaName() : options_.replica_name;
    options_.name += " [" + replica_ + "]";  // every log line names the replica
  }
  ~Impl() { Stop(); }

  Status Init();
  void Stop();
  ServerStats stats() const {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ServerStats s = stats_;
    s.clients_seen = rank_clients_.admitted() + query_clients_.admitted() + teach_clients_.admitted();
    s.clients_active = rank_clients_.size() + query_clients_.size() + teach_clients_.size();
    if (routes_) {
      const internal::ReplyRouteStats r = routes_->stats();
      s.reply_routes = r.routes;
      s.reply_slots = r.slots;
      s.reply_bytes = r.bytes;
      s.reply_routes_evicted = r.routes_evicted;
    }
    return s;
  }
  const std::string& replica() const { return replica_; }

 private:
  struct Endpoint {
    // Requests in the default partition (for any replica, or not yet in the client's
    // partition writer for this one) and in this replica's partition (dds_util.h).
    dds_entity_t reader = 0, own_reader = 0, writer = 0;
    dds_entity_t reply_topic = 0;
    internal::ReplyService service = internal::ReplyService::kRank;  // its reply routes (reply_routes.h)
    // Request writers whose participant has a reader matched on `writer` (see ReplyReaderMatched).
    std::unordered_set<dds_instance_handle_t> ready;
  };
  // A serving thread's waitset and its stop guard.
  struct Loop {
    dds_entity_t waitset = 0, guard = 0;
    std::thread thread;
  };
  Status MakeLoop(Loop* loop);
  StatusOr<Endpoint> MakeEndpoint(const dds_topic_descriptor_t* rq_desc, const char* rq_name,
                                  const dds_topic_descriptor_t* rr_desc, const char* rr_name, const Loop& loop);
  void RunRank();
  void RunQueries();
  // Waits on `loop`; returns false when the server stops (or the wait fails).
  bool Wait(const Loop& loop);
  // Takes everything available on `ep.reader` and handles it with `handle(sample)`; `clients`
  // is the table of the thread that serves `ep`.
  template <typename Request, typename Handler>
  void Drain(Endpoint& ep, internal::ClientTable& clients, Handler handle);
  template <typename Request, typename Handler>
  void DrainReader(dds_entity_t reader, Endpoint& ep, internal::ClientTable& clients, Handler& handle);
  // Waits (up to 1 s) until `ep`'s default-partition reply writer has matched a reader of the participant whose writer
  // `publication` sent a request: discovery runs both ways at once, and a client's first
  // request can arrive before this server knows the client's reply reader — a reply written
  // then would be lost (the topics are volatile) and the client would time out.
  void AwaitReplyReader(Endpoint& ep, dds_entity_t request_reader, dds_instance_handle_t publication);
  // One reply per request, whatever happens (docs/service.md, "One reply per request"): Handle*
  // runs *One (the request's conversion, the backend, the reply's conversion and its write, in
  // that order) inside Answer, which turns anything thrown into one kInternal error reply.
  template <typename Handle, typename ErrorReply>
  void Answer(const char* what, uint64_t client, uint64_t request_id, Handle handle, ErrorReply error_reply);
  void HandleRank(const cage_idl_RankRequest& rq);
  void HandleExplain(const cage_idl_ExplainRequest& rq);
  void HandleQuery(const cage_idl_GraphQueryRequest& rq);
  void RankOne(const cage_idl_RankRequest& rq, std::chrono::steady_clock::time_point start);
  StatusOr<embeddings::RankReply> AskOne(const cage_idl_RankRequest& rq, const embeddings::ValidRankRequest& request) const;
  void ExplainOne(const cage_idl_ExplainRequest& rq, std::chrono::steady_clock::time_point start);
  void QueryOne(const cage_idl_GraphQueryRequest& rq, std::chrono::steady_clock::time_point start);
  void TeachOne(const cage_idl_TeachRequest& rq, std::chrono::steady_clock::time_point start);
  // Teach (only for a backend that teaches): its own thread, so that a store commit never
  // delays rank or query; the reply is written after the backend's Teach returned, i.e. after
  // the label's batch is committed.
  Status StartTeach();
  void RunTeach();
  void HandleTeach(const cage_idl_TeachRequest& rq);
  // Writes a reply of `ep`'s service to `client`: on its route (its own reply partition), else
  // in the default partition (reply_routes.h); `bytes` (about its serialised size) is counted
  // in the reply memory budget.
  void Write(const Endpoint& ep, const void* sample, uint16_t slot, size_t bytes, const char* what, uint64_t client);
  void Count(const char* what, uint64_t client, uint64_t request_id, const Status& status,
             std::chrono::steady_clock::time_point start, const std::string& detail);

  // The replica's status (replicas.h), read by its publisher's thread.
  internal::ReplicaState State() const;
  // Sets the reply's `replica` (every reply names the replica that answered).
  template <typename Reply>
  void Sign(Reply* reply) const {
    internal::CopyBounded(replica_, reply->replica);
  }

  const ServiceBackend& backend_;
  ServerOptions options_;
  std::string replica_;
  std::unique_ptr<internal::StatusPublisher> status_;
  internal::Participant participant_;
  Endpoint rank_, explain_, query_;
  Loop rank_loop_, query_loop_;  // rank + explain; graph queries
  Endpoint teach_;
  Loop teach_loop_;
  std::unique_ptr<internal::ReplyRoutes> routes_;  // made after the endpoints, stopped before them
  bool teaching_ = false;  // teach_ and teach_loop_ exist
  std::atomic<bool> stop_{false};  // also the cancel flag of every running query
  bool running_ = false;

  mutable std::mutex stats_mu_;  // also guards the client tables (stats() reads them)
  ServerStats stats_;
  internal::ClientTable rank_clients_{options_.max_clients, options_.client_idle};   // rank + explain thread
  internal::ClientTable query_clients_{options_.max_clients, options_.client_idle};  // query thread
  internal::ClientTable teach_clients_{options_.max_clients, options_.client_idle};  // teach thread
};

StatusOr<Server::Impl::Endpoint> Server::Impl::MakeEndpoint(const dds_topic_descriptor_t* rq_desc,
                                                            const char* rq_name,
                                                            const dds_topic_descriptor_t* rr_desc,
                                                            const char* rr_name, const Loop& loop) {
  const dds_entity_t p = participant_.get();
  CAGE_ASSIGN_OR_RETURN(const internal::ServiceTopics topics,
                        internal::CreateServiceTopics(p, rq_desc, rq_name, rr_desc, rr_name));
  Endpoint ep;
  CAGE_ASSIGN_OR_RETURN(ep.reader, internal::CreateServiceReader(p, topics.request, rq_name, internal::kRequestQueue));
  {
    auto sub_qos = internal::Qos(dds_create_qos());
    const std::string partition = internal::kReplicaPartitionPrefix + replica_;
    const char* partitions[] = {partition.c_str()};
    dds_qset_partition(sub_qos.get(), 1, partitions);
    const dds_entity_t subscriber = dds_create_subscriber(p, sub_qos.get(), nullptr);
    if (subscriber < 0) return DdsError("dds_create_subscriber", subscriber);
    CAGE_ASSIGN_OR_RETURN(ep.own_reader,
                          internal::CreateServiceReader(subscriber, topics.request, rq_name, internal::kRequestQueue));
    CAGE_RETURN_IF_ERROR(
        internal::AttachReadCondition(loop.waitset, ep.own_reader, static_cast<dds_attach_t>(ep.own_reader)));
  }
  // KEEP_LAST 1 per reply slot: a writer keeps about `depth` serialised replies per instance
  // (reply_routes.h), and a slot's client waits for one reply at a time.
  ep.reply_topic = topics.reply;
  CAGE_ASSIGN_OR_RETURN(ep.writer, internal::CreateServiceWriter(p, topics.reply, rr_name, 1));
  CAGE_RETURN_IF_ERROR(internal::AttachReadCondition(loop.waitset, ep.reader, static_cast<dds_attach_t>(ep.reader)));
  return ep;
}

Status Server::Impl::MakeLoop(Loop* loop) {
  loop->waitset = dds_create_waitset(participant_.get());
  if (loop->waitset < 0) return DdsError("dds_create_waitset", loop->waitset);
  loop->guard = dds_create_guardcondition(participant_.get());
  if (loop->guard < 0) return DdsError("dds_create_guardcondition", loop->guard);
  const dds_return_t rc = dds_waitset_attach(loop->waitset, loop->guard, 0);
  if (rc < 0) return DdsError("dds_waitset_attach", rc);
  return Status::Ok();
}

Status Server::Impl::Init() {
  // A replica name is a DDS partition name too: no wildcards, nothing a log line would garble.
  if (replica_.empty() || replica_.size() > 200 ||
      !std::all_of(replica_.begin(), replica_.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.';
      })) {
    return InvalidArgumentError("replica name '" + replica_ + "': 1-200 letters, digits, '-', '_' or '.'");
  }
  CAGE_ASSIGN_OR_RETURN(participant_, internal::Participant::Create(options_.dds));
  CAGE_RETURN_IF_ERROR(MakeLoop(&rank_loop_));
  CAGE_RETURN_IF_ERROR(MakeLoop(&query_loop_));
  CAGE_ASSIGN_OR_RETURN(rank_, MakeEndpoint(&cage_idl_RankRequest_desc, internal::kRankRequestTopic,
                                            &cage_idl_RankReply_desc, internal::kRankReplyTopic, rank_loop_));
  CAGE_ASSIGN_OR_RETURN(explain_, MakeEndpoint(&cage_idl_ExplainRequest_desc, internal::kExplainRequestTopic,
                                               &cage_idl_ExplainReply_desc, internal::kExplainReplyTopic, rank_loop_));
  CAGE_ASSIGN_OR_RETURN(query_, MakeEndpoint(&cage_idl_GraphQueryRequest_desc, internal::kQueryRequestTopic,
                                             &cage_idl_GraphQueryReply_desc, internal::kQueryReplyTopic, query_loop_));
  if (backend_.teaches()) CAGE_RETURN_IF_ERROR(StartTeach());
  rank_.service = internal::ReplyService::kRank;
  explain_.service = internal::ReplyService::kExplain;
  query_.service = internal::ReplyService::kQuery;
  teach_.service = internal::ReplyService::kTeach;
  CAGE_ASSIGN_OR_RETURN(routes_, internal::ReplyRoutes::Start(
                                     participant_.get(),
                                     {rank_.reply_topic, explain_.reply_topic, query_.reply_topic, teach_.reply_topic},
                                     {rank_.writer, explain_.writer, query_.writer, teach_.writer},
                                     {.max_routes = options_.max_reply_routes,
                                      .byte_budget = options_.reply_memory_bytes,
                                      .name = options_.name}));
  CAGE_ASSIGN_OR_RETURN(status_, internal::StatusPublisher::Start(participant_.get(), replica_,
                                                                  [this] { return State(); }, options_.status_period));
  running_ = true;
  rank_loop_.thread = std::thread([this] { RunRank(); });
  query_loop_.thread = std::thread([this] { RunQueries(); });
  if (teaching_) teach_loop_.thread = std::thread([this] { RunTeach(); });
  spdlog::info("{}: serving on DDS domain {} ({}){}", options_.name, options_.dds.domain,
               options_.dds.config_xml.empty() ? "Cyclone default configuration" : "explicit configuration",
               teaching_ ? "; teach requests accepted" : "");
  return Status::Ok();
}

internal::ReplicaState Server::Impl::State() const {
  internal::ReplicaState s;
  if (options_.model_version) s.model_version = options_.model_version();
  s.store = options_.store;
  if (options_.graph) s.graph = options_.graph();
  if (options_.store_error) s.store_error = options_.store_error();
  std::lock_guard<std::mutex> lock(stats_mu_);
  s.rank_requests = stats_.rank_requests;
  s.explain_requests = stats_.explain_requests;
  s.query_requests = stats_.query_requests;
  s.other_replicas_requests = stats_.other_replicas_requests;
  return s;
}

void Server::Impl::Stop() {
  status_.reset();  // its instance is unregistered at once: clients move to the other replicas
  if (running_) {
    stop_ = true;  // a running query sees it within kg::kQueryCheckInterval rows
    for (Loop* loop : {&rank_loop_, &query_loop_}) dds_set_guardcondition(loop->guard, true);
    if (teaching_) dds_set_guardcondition(teach_loop_.guard, true);
    for (Loop* loop : {&rank_loop_, &query_loop_}) loop->thread.join();
    if (teaching_) teach_loop_.thread.join();
    routes_.reset();  // its discovery thread
    running_ = false;
    spdlog::info("{}: stopped; {}", options_.name, stats().ToString());
  }
  participant_ = internal::Participant();  // deletes every reader, writer and condition
}

bool Server::Impl::Wait(const Loop& loop) {
  if (stop_) return false;
  dds_attach_t triggered[8];
  const dds_return_t n = dds_waitset_wait(loop.waitset, triggered, 8, DDS_INFINITY);
  if (n < 0) {
    spdlog::error("{}: dds_waitset_wait: {}", options_.name, dds_strretcode(n));
    return false;
  }
  return !stop_;
}

// Every request is answered inside Answer's guard: nothing a request does escapes the loops.
void Server::Impl::RunRank() {
  while (Wait(rank_loop_)) {
    Drain<cage_idl_RankRequest>(rank_, rank_clients_, [this](const cage_idl_RankRequest& rq) { HandleRank(rq); });
    Drain<cage_idl_ExplainRequest>(explain_, rank_clients_,
                                                          [this](const cage_idl_ExplainRequest& rq) { HandleExplain(rq); });
  }
}

void Server::Impl::RunQueries() {
  while (Wait(query_loop_)) {
    Drain<cage_idl_GraphQueryRequest>(query_, query_clients_,
                                                                [this](const cage_idl_GraphQueryRequest& rq) { HandleQuery(rq); });
  }
}

void Server::Impl::AwaitReplyReader(Endpoint& ep, dds_entity_t request_reader, dds_instance_handle_t publication) {
  if (ep.ready.count(publication)) return;
  dds_builtintopic_endpoint_t* writer = dds_get_matched_publication_data(request_reader, publication);
  if (writer == nullptr) return;  // already gone
  const dds_guid_t client = writer->participant_key;
  dds_builtintopic_free_endpoint(writer);
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  // The default partition's writer (ReplyRoutes renews it; ep.writer was the first one).
  const dds_entity_t reply_writer = routes_ ? routes_->Fallback(ep.service) : ep.writer;
  while (!stop_) {
    dds_instance_handle_t readers[256];
    const dds_return_t n = dds_get_matched_subscriptions(reply_writer, readers, 256);
    bool same = false;
    for (dds_return_t i = 0; i < std::min<dds_return_t>(n, 256) && !same; ++i) {
      dds_builtintopic_endpoint_t* r = dds_get_matched_subscription_data(reply_writer, readers[i]);
      if (r == nullptr) continue;
      same = std::memcmp(&r->participant_key, &client, sizeof client) == 0;
      dds_builtintopic_free_endpoint(r);
    }
    // Matched, or given up (a reply reader elsewhere, or none): either way this writer's
    // requests are not waited for again.
    if (same || std::chrono::steady_clock::now() > give_up) {
      if (ep.ready.size() >= 4096) ep.ready.clear();  // bounded: a forgotten writer is checked again
      ep.ready.insert(publication);
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

template <typename Request, typename Handler>
void Server::Impl::Drain(Endpoint& ep, internal::ClientTable& clients, Handler handle) {
  for (const dds_entity_t reader : {ep.own_reader, ep.reader}) DrainReader<Request>(reader, ep, clients, handle);
}

template <typename Request, typename Handler>
void Server::Impl::DrainReader(dds_entity_t reader, Endpoint& ep, internal::ClientTable& clients, Handler& handle) {
  constexpr int kBatch = 16;
  while (true) {
    void* samples[kBatch] = {nullptr};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(reader, samples, infos, kBatch, kBatch);
    if (n <= 0) {
      if (n < 0) spdlog::error("{}: dds_take: {}", options_.name, dds_strretcode(n));
      return;
    }
    for (int i = 0; i < n; ++i) {
      if (stop_) break;  // stopping: the remaining requests get no reply (clients see the server leave)
      const auto& rq = *static_cast<const Request*>(samples[i]);
      if (!infos[i].valid_data) continue;
      if (rq.replica[0] != '\0' && replica_ != rq.replica) {  // another replica's (cage.idl)
        std::lock_guard<std::mutex> lock(stats_mu_);
        ++stats_.other_replicas_requests;
        continue;
      }
      {
        // A copy of a request written while it was being answered (a client re-sends an
        // unanswered request while discovery may have lost it, client.h) is the same question
        // and is not worked on again (a slow graph query would otherwise run once per copy); a
        // copy written after the answer means the answer was lost: it is answered again.
        std::lock_guard<std::mutex> lock(stats_mu_);
        if (clients.IsCopyOfAnswered(rq.client, rq.request_id, infos[i].source_timestamp)) {
          ++stats_.duplicates_ignored;
          continue;
        }
      }
      // A client with a reply route reads its own partition: its route existed before it could
      // call (reply_routes.h). Only a program reading the default partition is waited for.
      if (!routes_ || !routes_->Known(ep.service, rq.client)) AwaitReplyReader(ep, reader, infos[i].publication_handle);
      try {
        handle(rq);  // answers even what throws (Answer); this catch is for its error reply failing too
      } catch (...) {
        spdlog::error("{}: request from client {:016x}: not even an error reply could be written", options_.name,
                      rq.client);
      }
      std::lock_guard<std::mutex> lock(stats_mu_);
      clients.Answered(rq.client, rq.request_id, dds_time(), std::chrono::steady_clock::now());
    }
    dds_return_loan(reader, samples, n);
    if (n < kBatch || stop_) return;
  }
}

void Server::Impl::Write(const Endpoint& ep, const void* sample, uint16_t slot, size_t bytes, const char* what,
                         uint64_t client) {
  bool routed = false;
  const dds_entity_t writer = routes_ ? routes_->WriterFor(ep.service, client, slot, bytes, &routed) : ep.writer;
  const dds_return_t rc = dds_write(writer, sample);
  if (rc >= 0) return;
  // Nothing after the write may throw (Answer would write a second reply): the log is guarded.
  try {
    spdlog::error("{}: writing the {} reply to client {:016x}: {}", options_.name, what, client, dds_strretcode(rc));
  } catch (...) {
  }
}

void Server::Impl::Count(const char* what, uint64_t client, uint64_t request_id, const Status& status,
                         std::chrono::steady_clock::time_point start, const std::string& detail) {
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  {
    std::lock_guard<std::mutex> lock(stats_mu_);
    if (what[0] == 'r') ++stats_.rank_requests;
    else if (what[0] == 'e') ++stats_.explain_requests;
    else if (what[0] == 't') ++stats_.teach_requests;
    else ++stats_.query_requests;
    if (!status.ok()) ++stats_.error_replies;
    stats_.busy_seconds += seconds;
  }
  spdlog::debug("{}: {} client={:016x} request={} {} -> {} ({:.3f} ms)", options_.name, what, client, request_id,
                detail, status.ok() ? std::string("ok") : status.ToString(), seconds * 1e3);
}

namespace {
// What was thrown, for the error reply: a std::exception's what(), else that it was something else.
Status ThrownStatus(const char* what, std::exception_ptr thrown) {
  std::string detail;
  try {
    std::rethrow_exception(thrown);
  } catch (const std::exception& e) {
    detail = e.what();
  } catch (...) {
    detail = "an exception that is not a std::exception";
  }
  return InternalError(std::string("the server failed on this ") + what + " request: " + detail +
                       " (the request was not applied; docs/service.md, \"One reply per request\")");
}
}  // namespace

template <typename Handle, typename ErrorReply>
void Server::Impl::Answer(const char* what, uint64_t client, uint64_t request_id, Handle handle,
                          ErrorReply error_reply) {
  const auto start = std::chrono::steady_clock::now();
  std::exception_ptr thrown;
  try {
    handle(start);  // converts the request, calls the backend, builds and writes the reply (last)
    return;
  } catch (...) {
    thrown = std::current_exception();
  }
  // Nothing was written (the write is the handler's last step and does not throw): one error reply.
  const Status status = ThrownStatus(what, thrown);
  spdlog::error("{}: {} request {} from client {:016x}: {}", options_.name, what, request_id, client,
                status.message());
  Count(what, client, request_id, status, start, "thrown");
  error_reply(status);
}

void Server::Impl::HandleRank(const cage_idl_RankRequest& rq) {
  Answer("rank", rq.client, rq.request_id, [&](std::chrono::steady_clock::time_point start) { RankOne(rq, start); },
         [&](const Status& status) {
           internal::RankReplyWire wire(rq.client, rq.request_id, status, nullptr);
           Sign(&wire.sample());
           Write(rank_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "rank", rq.client);
         });
}

// An ask request (RankRequest.ask_count > 0, cage.idl): the backend's Ask, answered as a rank reply.
StatusOr<embeddings::RankReply> Server::Impl::AskOne(const cage_idl_RankRequest& rq,
                                                     const embeddings::ValidRankRequest& request) const {
  CAGE_ASSIGN_OR_RETURN(const embeddings::LabelCriterion criterion,
                        embeddings::ParseLabelCriterion(std::string_view(rq.ask_criterion)));
  const embeddings::LabelQueryOptions options{.count = static_cast<int>(std::min<uint32_t>(rq.ask_count, INT32_MAX)),
                                              .criterion = criterion};
  return backend_.Ask(request, options);
}

void Server::Impl::RankOne(const cage_idl_RankRequest& rq, std::chrono::steady_clock::time_point start) {
  // Validated once, here where it enters (ServiceBackend's contract); the backend checks nothing again.
  const StatusOr<embeddings::ValidRankRequest> valid = internal::TakeRankRequest(rq.body);
  const StatusOr<embeddings::RankReply> reply = !valid.ok()        ? StatusOr<embeddings::RankReply>(valid.status())
                                                : rq.ask_count > 0 ? AskOne(rq, *valid)
                                                                   : backend_.Rank(*valid);
  const Status status = reply.ok() ? Status::Ok() : reply.status();
  internal::RankReplyWire wire(rq.client, rq.request_id, status, reply.ok() ? &*reply : nullptr);
  // Counted before the reply leaves, so a client that reads stats() after its reply sees it.
  const bool rejected = reply.ok() && reply->rejected;
  if (rejected) {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.rejected;
  }
  Count("rank", rq.client, rq.request_id, status, start,
        "task=" + std::string(rq.body.context.task) + " grasps=" + std::to_string(rq.body.grasps._length) +
            (rejected ? " rejected" : "") + (rq.ask_count > 0 ? " ask=" + std::to_string(rq.ask_count) : ""));
  Sign(&wire.sample());
  Write(rank_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "rank", rq.client);
}

void Server::Impl::HandleExplain(const cage_idl_ExplainRequest& rq) {
  Answer("explain", rq.client, rq.request_id,
         [&](std::chrono::steady_clock::time_point start) { ExplainOne(rq, start); },
         [&](const Status& status) {
           internal::ExplainReplyWire wire(rq.client, rq.request_id, status, nullptr);
           Sign(&wire.sample());
           Write(explain_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "explain", rq.client);
         });
}

void Server::Impl::ExplainOne(const cage_idl_ExplainRequest& rq, std::chrono::steady_clock::time_point start) {
  const std::string grasp_id = rq.grasp_id;
  const std::string versus_id = rq.versus_id;  // "" = no contrast
  // Validated once, here (ServiceBackend's contract).
  const StatusOr<embeddings::ValidRankRequest> valid = internal::TakeExplainRequest(rq.body, grasp_id, versus_id);
  const StatusOr<embeddings::ExplainReply> grasp =
      !valid.ok()          ? StatusOr<embeddings::ExplainReply>(valid.status())
      : versus_id.empty() ? backend_.Explain(*valid, grasp_id)
                          : backend_.ExplainVersus(*valid, grasp_id, versus_id);
  const Status status = grasp.ok() ? Status::Ok() : grasp.status();
  internal::ExplainReplyWire wire(rq.client, rq.request_id, status, grasp.ok() ? &*grasp : nullptr);
  Count("explain", rq.client, rq.request_id, status, start, "task=" + std::string(rq.body.context.task) + " grasp=" + grasp_id);
  Sign(&wire.sample());
  Write(explain_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "explain", rq.client);
}

void Server::Impl::HandleQuery(const cage_idl_GraphQueryRequest& rq) {
  Answer("graph query", rq.client, rq.request_id,
         [&](std::chrono::steady_clock::time_point start) { QueryOne(rq, start); },
         [&](const Status& status) {
           internal::QueryReplyWire wire(rq.client, rq.request_id, status, nullptr);
           Sign(&wire.sample());
           Write(query_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "graph query", rq.client);
         });
}

void Server::Impl::QueryOne(const cage_idl_GraphQueryRequest& rq, std::chrono::steady_clock::time_point start) {
  const std::string pattern = rq.pattern;
  size_t limit = rq.limit == 0 ? kg::QueryLimits::kMaxRows : rq.limit;
  if (limit > kg::QueryLimits::kMaxRows) limit = kg::QueryLimits::kMaxRows;
  // The budget: the server's bound on rows scanned; the client's deadline (its timeout, sent
  // with the request) or the server's longest query time, whichever is shorter; the stop flag.
  const auto max_time = std::chrono::duration_cast<std::chrono::milliseconds>(options_.query_max_time);
  const bool client_sooner = rq.timeout_ms > 0 && std::chrono::milliseconds(rq.timeout_ms) < max_time;
  const std::chrono::milliseconds budget_time = client_sooner ? std::chrono::milliseconds(rq.timeout_ms) : max_time;
  kg::QueryBudget budget{
      .max_rows_scanned = options_.query_max_rows_scanned,
      .deadline = start + budget_time,
      .deadline_source = (client_sooner ? "the request's deadline (" : "the server's query time bound (") +
                         std::to_string(budget_time.count()) + " ms)",
      .cancel = &stop_};
  StatusOr<kg::QueryResult> result = InvalidArgumentError("pattern: empty");
  if (!pattern.empty()) {
    result = backend_.Query(pattern, limit, budget);
  }
  const Status status = result.ok() ? Status::Ok() : result.status();
  internal::QueryReplyWire wire(rq.client, rq.request_id, status, result.ok() ? &*result : nullptr);
  Count("query", rq.client, rq.request_id, status, start,
        "rows=" + std::to_string(result.ok() ? result->rows.size() : 0));
  Sign(&wire.sample());
  if (options_.model_version) internal::CopyBounded(options_.model_version(), wire.sample().model_version);
  Write(query_, &wire.sample(), wire.sample().slot, internal::ApproxBytes(wire.sample()), "graph query", rq.client);
}

// ---- Teach ----------------------------------------------------------------------------------

Status Server::Impl::StartTeach() {
  CAGE_RETURN_IF_ERROR(MakeLoop(&teach_loop_));
  CAGE_ASSIGN_OR_RETURN(teach_, MakeEndpoint(&cage_idl_TeachRequest_desc, internal::kTeachRequestTopic,
                                             &cage_idl_TeachReply_desc, internal::kTeachReplyTopic, teach_loop_));
  teaching_ = true;
  return Status::Ok();
}

void Server::Impl::RunTeach() {
  while (Wait(teach_loop_)) {
    Drain<cage_idl_TeachRequest>(teach_, teach_clients_, [this](const cage_idl_TeachRequest& rq) { HandleTeach(rq); });
  }
}

void Server::Impl::HandleTeach(const cage_idl_TeachRequest& rq) {
  Answer("teach", rq.client, rq.request_id, [&](std::chrono::steady_clock::time_point start) { TeachOne(rq, start); },
         [&](const Status& status) {
           cage_idl_TeachReply reply;
           std::string message;
           internal::ToWire(rq.client, rq.request_id, status, TeachAck{}, &message, &reply);
           Sign(&reply);
           Write(teach_, &reply, reply.slot, sizeof reply, "teach", rq.client);
         });
}

void Server::Impl::TeachOne(const cage_idl_TeachRequest& rq, std::chrono::steady_clock::time_point start) {
  const TeachRequest request = internal::FromWire(rq);
  // Returns once the label's batch is committed (or refused): only then is the ack written.
  const StatusOr<TeachAck> ack = backend_.Teach(request);
  const Status status = ack.ok() ? Status::Ok() : ack.status();
  cage_idl_TeachReply reply;
  std::string message;
  internal::ToWire(rq.client, rq.request_id, status, ack.ok() ? *ack : TeachAck{}, &message, &reply);
  Count("teach", rq.client, rq.request_id, status, start,
        "teach_id=" + request.teach_id + " grasp=" + request.grasp + " label=" + std::to_string(request.label) +
            (ack.ok() && ack->repeated ? " repeated" : ""));
  Sign(&reply);
  Write(teach_, &reply, reply.slot, sizeof reply, "teach", rq.client);
}

StatusOr<std::unique_ptr<Server>> Server::Start(const ServiceBackend& backend, const ServerOptions& options) {
  auto impl = std::make_unique<Impl>(backend, options);
  CAGE_RETURN_IF_ERROR(impl->Init());
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() = default;
void Server::Stop() { impl_->Stop(); }
ServerStats Server::stats() const { return impl_->stats(); }
std::string Server::replica_name() const { return impl_->replica(); }

}  // namespace cage::api
