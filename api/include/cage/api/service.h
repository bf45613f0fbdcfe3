// cage::api::Server — the CAGE service on Cyclone DDS: rank, explain and graph query over
// request/reply topics (wire contract: api/idl/cage.idl, design: docs/service.md).
//
// The server owns a DDS participant and two threads that take requests, hand them to the
// ServiceBackend as they arrived (validated once, by the server, as it takes them: see the
// backend's contract below) and write one reply per request: one thread for rank and explain, one for
// graph queries, so that a costly query never delays a rank request. A backend that teaches
// (ServiceBackend::teaches) gets a third thread and the teach topics: a store commit never
// delays a rank or a query, and a teach is acknowledged only once its label is committed. Every query runs under a
// budget (ServerOptions: rows scanned, time) and is cancelled when the server stops.
// Every failure — unknown vocabulary, bad numbers, oversized lists, malformed patterns, a
// backend error — becomes an error reply with a cage::StatusCode; nothing a client sends can
// stop the server.
// Several servers may serve one domain as replicas (ServerOptions::replica_name, docs/service.md
// "Replicas"): each publishes its status, answers the requests addressed to it (or to any), and
// names itself in every reply.
//
//   auto ranker = cage::embeddings::Ranker::FromModelFile(*store, "model.cage");
//   auto backend = cage::api::MakeRankerBackend(*store, **ranker);
//   auto server = cage::api::Server::Start(*backend, {.dds = {.domain = 7}});
//   ...                     // serve until told to stop
//   (*server)->Stop();      // or destroy it; prints nothing, see stats()
//
// Thread safety: Rank and Explain are called from the rank thread, one at a time; Query from
// the query thread, one at a time, possibly while a Rank runs (the backend's const methods
// must allow that; the Ranker and TripleStore's const methods do); Teach from the teach
// thread, one at a time, while the others run. The backend must outlive the server.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "cage/api/config.h"
#include "cage/api/teach.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/query.h"
#include "cage/kg/status.h"

namespace cage::embeddings {
class Ranker;
}
namespace cage::kg {
class TripleStore;
}

namespace cage::api {

// What the service answers with: the server's one call per request.
//
// Who checks what:
//  - The server validates a rank or explain request once, as it takes it off the wire:
//    embeddings::ValidRankRequest::Check (ValidateRankRequest's errors, kInvalidArgument /
//    kOutOfRange naming the field, for a malformed request: text that is not UTF-8 or holds a
//    NUL included), and Explain's grasp id as a request string ("grasp_id: ..."). A request
//    that fails is answered with that error; the backend never sees it.
//  - The backend gets a ValidRankRequest (the type says it was checked) and checks nothing
//    again; it returns kNotFound for unknown vocabulary, objects, parts or grasp ids, as
//    MakeRankerBackend's embeddings::Ranker does.
//  - Query gets a non-empty pattern, `limit` already capped at kg::QueryLimits::kMaxRows and
//    the server's budget; a malformed pattern is the backend's error (kg::RunQuery's).
//  - Errors are values: a backend must not throw. (The server still turns an escaping
//    exception into a kInternal reply, so a bug cannot stop it.)
// Every error status becomes the error reply the client sees, code and message unchanged.
class ServiceBackend {
 public:
  virtual ~ServiceBackend() = default;
  virtual StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const = 0;
  // The full trace of the candidate `grasp_id` (kNotFound if the request has none). The reply
  // names the model that answered (RankReply::model_version likewise for Rank).
  virtual StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& request,
                                                     std::string_view grasp_id) const = 0;
  // The same with the contrast steps against the candidate `versus_id` (Ranker::Explain's
  // three-argument form); "" = Explain. Default: kUnimplemented for a non-empty `versus_id`.
  virtual StatusOr<embeddings::ExplainReply> ExplainVersus(const embeddings::ValidRankRequest& request,
                                                           std::string_view grasp_id,
                                                           std::string_view versus_id) const {
    if (versus_id.empty()) return Explain(request, grasp_id);
    return UnimplementedError("this CAGE backend does not explain one grasp against another");
  }
  // `limit` is already capped at kg::QueryLimits::kMaxRows; `budget` carries the server's
  // bound on rows scanned, the request's deadline and the server's stop flag (pass it on to
  // kg::RunQuery: it is what keeps a query from running on).
  virtual StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                          const kg::QueryBudget& budget) const = 0;

  // ---- Ask (docs/service.md, "Ask for labels") ------------------------------------------
  // The grasps of the request's context whose labels would teach the model most
  // (embeddings::AskForLabels' contract: its validation and typed errors). Default: kUnimplemented.
  virtual StatusOr<embeddings::RankReply> Ask(const embeddings::ValidRankRequest& request,
                                              const embeddings::LabelQueryOptions& options) const {
    return UnimplementedError("this CAGE backend does not answer ask requests");
  }

  // ---- Teach (docs/service.md, "Teach") -------------------------------------------------
  // Whether this backend writes taught labels. A server creates the teach service's topics
  // (and its teach thread) only for a backend that teaches, so a server over a read-only graph
  // does not advertise a service it cannot give: a client's Teach then finds no teach server
  // (kUnavailable) rather than a server that always says no.
  virtual bool teaches() const { return false; }
  // Validates and writes one label (teach.h: ApplyTeach's contract); returns only once the
  // label is committed. Called from the server's teach thread, one at a time, while Rank and
  // Query may run. Default: kUnimplemented.
  virtual StatusOr<TeachAck> Teach(const TeachRequest& request) const {
    return UnimplementedError("this CAGE backend does not teach");
  }
};

// The production backend: embeddings::Ranker for rank/explain, kg::RunPatternOrSparql (the short
// pattern form or SPARQL) for queries.
// Both references must outlive the backend.
std::unique_ptr<ServiceBackend> MakeRankerBackend(const kg::TripleStore& store,
                                                  const embeddings::Ranker& ranker);

// The production backend over a store that other processes write (`cage serve`, with a
// kg::StoreFollower refreshing `store`): every call reads under store.LockForReading(), so a
// refresh never lands in the middle of one, and SetRanker swaps in the ranker built for the
// refreshed graph (its precedents walked again) between calls — a call keeps the ranker it
// started with. The store must outlive the backend.
class LiveRankerBackend : public ServiceBackend {
 public:
  LiveRankerBackend(const kg::TripleStore& store, std::shared_ptr<const embeddings::Ranker> ranker);
  ~LiveRankerBackend() override;
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const override;
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& request,
                                             std::string_view grasp_id) const override;
  StatusOr<embeddings::ExplainReply> ExplainVersus(const embeddings::ValidRankRequest& request, std::string_view grasp_id,
                                                   std::string_view versus_id) const override;
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  const kg::QueryBudget& budget) const override;
  StatusOr<embeddings::RankReply> Ask(const embeddings::ValidRankRequest& request,
                                      const embeddings::LabelQueryOptions& options) const override;
  // Any thread; the next call uses `ranker`.
  void SetRanker(std::shared_ptr<const embeddings::Ranker> ranker);
  std::shared_ptr<const embeddings::Ranker> ranker() const;

 private:
  const kg::TripleStore& store_;
  mutable std::mutex mu_;  // guards ranker_ (the pointer, not the ranker)
  std::shared_ptr<const embeddings::Ranker> ranker_;
};

// A backend that teaches: Rank, Explain and Query are `inner`'s; Teach is ApplyTeach on
// `store` (through "dds teach"), then `on_taught` with the ack (on the teach thread; the
// retrainer counts labels with it). `store` may be the one `inner` reads (kg::TripleStore
// serialises writes, and readers hold LockForReading). Both must outlive the backend.
class TeachingBackend : public ServiceBackend {
 public:
  TeachingBackend(const ServiceBackend& inner, kg::TripleStore& store,
                  std::function<void(const TeachAck&)> on_taught = {});
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const override {
    return inner_.Rank(request);
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& request,
                                             std::string_view grasp_id) const override {
    return inner_.Explain(request, grasp_id);
  }
  StatusOr<embeddings::ExplainReply> ExplainVersus(const embeddings::ValidRankRequest& request, std::string_view grasp_id,
                                                   std::string_view versus_id) const override {
    return inner_.ExplainVersus(request, grasp_id, versus_id);
  }
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  const kg::QueryBudget& budget) const override {
    return inner_.Query(pattern, limit, budget);
  }
  StatusOr<embeddings::RankReply> Ask(const embeddings::ValidRankRequest& request,
                                      const embeddings::LabelQueryOptions& options) const override {
    return inner_.Ask(request, options);
  }
  bool teaches() const override { return true; }
  StatusOr<TeachAck> Teach(const TeachRequest& request) const override;
  uint64_t labels_taught() const { return labels_taught_; }

 private:
  const ServiceBackend& inner_;
  kg::TripleStore& store_;
  std::function<void(const TeachAck&)> on_taught_;
  mutable std::atomic<uint64_t> labels_taught_{0};
};

struct ServerOptions {
  DdsOptions dds;
  // Bounds on every graph query (docs/service.md): index rows its join may scan, and the
  // longest it may run whatever the client's deadline (the request's timeout_ms, when
  // shorter, is the budget). Over a bound the reply is out_of_range / deadline_exceeded.
  size_t query_max_rows_scanned = kg::QueryBudget::kDefaultMaxRowsScanned;
  std::chrono::milliseconds query_max_time{10000};
  // Per-client state (docs/service.md, "Per-client state"): the server remembers at most
  // `max_clients` client ids — for each, the instance of its replies on the three reply
  // writers — and forgets an id idle for `client_idle` (or the least recently seen one when a
  // new id comes to a full table). A forgotten client that calls again is simply new again.
  size_t max_clients = 1024;
  std::chrono::milliseconds client_idle{60000};
  // Reply routing and memory (docs/service.md, "Reply routing", "Reply memory"): each client's
  // replies are written into its own reply partition, by a writer made for it (a route), at
  // most `max_reply_routes` of them (one per client and service); the replies kept by DDS for
  // the routes and for the default partition's reply slots are bounded by
  // `reply_memory_bytes` (about one serialised reply each). Beyond either bound the least
  // recently used route is deleted (made again when its client next calls) and the least
  // recently used slot released.
  size_t max_reply_routes = 1024;
  size_t reply_memory_bytes = size_t{32} << 20;
  // Name logged with every request line and the summary (with the replica name after it).
  std::string name = "cage";
  // Replicas (docs/service.md, "Replicas"): this server's name among the servers of the domain
  // ("" = "<host>-<pid>-<random>"); every reply names it and its status (topic cage_status)
  // carries it with the model version and store below, every `status_period` and on a change.
  // Requests addressed to another replica are ignored.
  std::string replica_name{};
  std::string store{};                         // what the status names as the store served
  std::function<std::string()> model_version{};  // the model served now (null: ""); any thread
  // What the store holds now ("<triples> triples, commit <n>": replicas of one store agree once
  // they have followed its commits) and why the store does not answer ("" = it does); any
  // thread, null = not known. `cage status` compares the first and reports the second.
  std::function<std::string()> graph{};
  std::function<std::string()> store_error{};
  std::chrono::milliseconds status_period{1000};
};

struct ServerStats {
  size_t rank_requests = 0, explain_requests = 0, query_requests = 0, teach_requests = 0;
  size_t error_replies = 0;    // replies with a non-ok status
  size_t rejected = 0;         // rank replies with rejected = true
  size_t clients_seen = 0;     // client ids admitted (an id seen again after it was forgotten counts again)
  size_t clients_active = 0;   // client ids remembered now (<= ServerOptions::max_clients)
  size_t duplicates_ignored = 0;  // copies of a request re-sent while it was being answered
  size_t other_replicas_requests = 0;  // requests addressed to another replica (ignored)
  size_t reply_routes = 0;          // route writers now (<= ServerOptions::max_reply_routes)
  size_t reply_slots = 0;           // default-partition reply slots holding a reply now
  size_t reply_bytes = 0;           // bytes accounted to both (<= ServerOptions::reply_memory_bytes)
  size_t reply_routes_evicted = 0;  // routes deleted for the bounds
  double busy_seconds = 0;     // time spent handling requests (backend + wire)
  std::string ToString() const;  // one line for the log
};

class Server {
 public:
  // Creates the DDS entities and starts the serving thread. kUnavailable if DDS fails.
  static StatusOr<std::unique_ptr<Server>> Start(const ServiceBackend& backend,
                                                 const ServerOptions& options);
  ~Server();  // Stop()
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Stops the thread and deletes the DDS entities (clients see the server leave at once).
  // Idempotent.
  void Stop();
  ServerStats stats() const;
  // This server's replica name (ServerOptions::replica_name, or the one made up).
  std::string replica_name() const;

  class Impl;

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::api
