// cage::api::Client — the library a robot program links to ask a CAGE server (cage serve)
// to rank, explain or query, synchronously and with a timeout.
//
//   auto client = cage::api::Client::Connect({.dds = {.domain = 7}});
//   if (!client.ok()) ...;
//   if (!(*client)->WaitForServer(std::chrono::seconds(2)).ok()) ...;   // optional
//   auto reply = (*client)->Rank(request, std::chrono::milliseconds(500));
//   if (!reply.ok()) {
//     switch (reply.status().code()) {
//       case cage::StatusCode::kUnavailable:      // no server, or the server was lost
//       case cage::StatusCode::kDeadlineExceeded: // no reply in time
//       default:                                  // the server's error reply (or the same
//     }                                           //   check done locally before sending)
//   }
//
// Guarantees: a call returns within its timeout (plus a few ms); a reply is only ever the one
// for this client's current request (other clients' replies never reach it: the server writes
// them into their own reply partitions; stale replies of earlier timed-out calls are dropped);
// when the server dies the call returns kUnavailable within about a second (liveliness lease
// 500 ms) instead of waiting out its timeout. A request is written again while no reply has
// yet shown that the server matched this client (discovery is one-sided for a moment; see
// ClientOptions::first_resend_after),
// so the server may see a request id twice and must answer it the same way. With
// validate_before_sending (the default) a request that breaks RequestLimits is refused
// locally with the status the server would send; without it, lists up to twice their limit
// travel and the server answers out_of_range, and only what the wire cannot carry is refused
// locally (same status). A traced RankReply carries the steps shared by all grasps
// once, in context_steps (see rank_request.h).
//
// Replicas (docs/service.md, "Replicas"): with several servers on the domain, each publishing
// its status, a call goes to ONE live replica — the first for this client's id in rendezvous
// order, so a client sticks to one — and the others are not sent it (it goes in that replica's
// DDS partition). When that replica's liveliness is lost (killed, stopped, or gone) the call is
// sent at once to the next live one; when no rank or explain reply came after hedge_after it is
// sent to a second replica too, and after twice that to every replica. The first reply is
// delivered, later ones dropped: a call returns exactly one reply or a typed error. Rank, explain and graph query are idempotent, so answering a
// request twice is harmless. Before any replica status is seen (older servers, the first moments
// of a client), a request is for any server, as without replicas. last_replica() names who
// answered; replicas serving different model versions or stores are logged once as a warning.
//
// Thread safety: calls are serialised by an internal mutex; use one Client per thread for
// parallel requests.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "cage/api/config.h"
#include "cage/api/teach.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/query.h"
#include "cage/kg/status.h"

namespace cage::api {

struct ClientOptions {
  DdsOptions dds;
  // Run ValidateRankRequest before sending (saves a round trip). When false only the wire
  // bounds are checked locally and everything else is left to the server (tests use this to
  // exercise the server's error replies).
  bool validate_before_sending = true;
  // Until the first reply from a server shows that it has matched this client both ways, a
  // request whose reply has not come is written again after this gap (then twice the gap,
  // at most 1 s apart). 0 turns re-sending off.
  std::chrono::milliseconds first_resend_after{500};
  // Replicas: only those serving this model version ("<hash>@<trained at>", as replies name
  // it) are asked; kFailedPrecondition when live replicas are known and none serves it. "" =
  // any while the replicas agree; when they serve different versions, the one of
  // RoutedModelVersion (below), the same for every client (logged as a warning). A first call
  // waits for the replicas' statuses (until none new for 0.1 s; at most 0.6 s and a quarter of
  // its timeout), so that a one-shot client routes on the whole view, not the first replica seen.
  std::string model_version{};
  // A rank or explain call unanswered this long is also sent to a second live replica (then,
  // after 2x, to all); 0 = never. A call then moves only when its replica's liveliness is lost,
  // as graph queries always do (they may rightly take seconds: hedging would repeat the work).
  std::chrono::milliseconds hedge_after{100};
};

// One replica as its status shows it (Client::Replicas, `cage status`).
struct ReplicaInfo {
  std::string name, model_version, store, host;
  std::string graph;        // what its store holds ("<triples> triples, commit <n>"); "" = not known
  std::string store_error;  // "" = its store answers; else why not
  int64_t pid = 0, started_unix_ms = 0;
  uint64_t rank_requests = 0, explain_requests = 0, query_requests = 0;
  uint64_t other_replicas_requests = 0;  // requests for other replicas that it ignored
  bool alive = false;
};

struct ClientStats {
  size_t calls = 0;
  size_t stale_replies_dropped = 0;  // replies to earlier (timed-out) requests
  size_t replies_received = 0;       // every reply sample taken from the reply readers, own or not
  size_t foreign_replies_seen = 0;   // of those, replies to another client (0: DDS routes each client
                                     // only its own, docs/service.md "Reply routing")
  size_t resends = 0;                // requests written again before a first reply (discovery)
  size_t failovers = 0;              // requests sent again because their replica's liveliness was lost
  size_t hedges = 0;                 // requests sent to another replica because no reply came in time
  size_t late_replies_dropped = 0;   // replies to a request already answered (by another replica)
};

// The model version a client without ClientOptions::model_version is routed to when the live
// replicas serve different ones: the version most of them serve; on a tie the one the most
// recently started of those replicas serves (a replica started after a model change), then the
// greatest name. "" when `live` is empty. The same for every client that sees the same replicas,
// so one-shot clients (`cage rank`) get the same model run after run; `cage status` prints it.
std::string RoutedModelVersion(const std::vector<ReplicaInfo>& live);

class Client {
 public:
  // Creates a participant and the request writers / reply readers. kUnavailable if DDS fails.
  static StatusOr<std::unique_ptr<Client>> Connect(const ClientOptions& options);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // Ok once a server is matched on rank, explain and graph query (the teach service is not
  // looked at: a robot may not create its topics); kUnavailable after `timeout` otherwise.
  Status WaitForServer(std::chrono::milliseconds timeout);
  // True when a live server is matched right now on rank, explain and graph query (non-blocking).
  bool ServerAvailable() const;

  StatusOr<embeddings::RankReply> Rank(const embeddings::RankRequest& request,
                                       std::chrono::milliseconds timeout);
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::RankRequest& request,
                                            std::string_view grasp_id,
                                            std::chrono::milliseconds timeout);
  // The same with the contrast of `grasp_id` against the candidate `versus_id` ("" = Explain):
  // the reply's trace adds the contrast steps (embeddings::Ranker::Explain's three-argument form).
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::RankRequest& request,
                                            std::string_view grasp_id, std::string_view versus_id,
                                            std::chrono::milliseconds timeout);
  // The grasps of the request's context whose labels would teach the served model most
  // (`cage ask`; embeddings/label_query.h), sent as a rank request with ask_count (cage.idl) to
  // the same replicas: the reply's grasps are the asked ones, most informative first, each with
  // one "ask" step. Options and request are checked before sending (the same typed errors).
  StatusOr<embeddings::RankReply> Ask(const embeddings::RankRequest& request,
                                      const embeddings::LabelQueryOptions& options,
                                      std::chrono::milliseconds timeout);
  // `limit` 0 = the server's cap (kg::QueryLimits::kMaxRows).
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  std::chrono::milliseconds timeout);

  // Teaches one label (teach.h; docs/service.md, "Teach"): returns once the server has
  // committed it — the ack is durable, a kill -9 of the server right after it loses nothing.
  //
  //   cage::api::TeachRequest t{.teach_id = "op-42-0007", .object = "cage:perceived_mug_1",
  //                             .task = "pour", .state = "hot", .grasp = "cage:perceived_mug_1_grasp_3",
  //                             .label = cage::kg::vocab::kNotSuitable, .by = "alice"};
  //   auto ack = client->Teach(t, std::chrono::seconds(2));
  //   if (!ack.ok() && ack.status().code() == cage::StatusCode::kDeadlineExceeded)
  //     ack = client->Teach(t, std::chrono::seconds(2));   // same teach_id: written at most once
  //
  // The teach service's topics are created by the first Teach call, not by Connect: under DDS
  // Security only the operator role may create them, and a robot's Connect, WaitForServer and
  // ServerAvailable work without them. Errors: kPermissionDenied when this identity may not
  // teach (nothing is sent; every later Teach says the same); kInvalidArgument / kOutOfRange
  // for malformed fields (checked here, as the server would); kUnavailable when no server
  // accepts teach requests (a server teaches only over a writable store, `cage serve --store`);
  // the server's error replies: kNotFound for an unknown object, grasp, task or state,
  // kInvalidArgument for a grasp of another object, kAlreadyExists for a teach_id used for
  // another label — in every error case nothing was written. Give every label a teach_id of your
  // own to make retries safe; an empty one gets a fresh id per call ("<client id>-<n>"), which
  // covers only this call's own re-sends.
  StatusOr<TeachAck> Teach(const TeachRequest& request, std::chrono::milliseconds timeout);

  // The live replicas as their statuses show them, after waiting up to `settle` for statuses
  // to arrive (0: what is known now).
  std::vector<ReplicaInfo> Replicas(std::chrono::milliseconds settle);
  // The replica that answered the last call ("" before any, or a server without a name).
  std::string last_replica() const;

  uint64_t id() const;  // this client's identity on the wire
  ClientStats stats() const;

  class Impl;

 private:
  explicit Client(std::unique_ptr<Impl> impl);
  // Rank and Ask: one rank request, `ask_count` 0 for a ranking.
  StatusOr<embeddings::RankReply> CallRank(const embeddings::RankRequest& request, uint32_t ask_count,
                                           std::string_view ask_criterion, std::chrono::milliseconds timeout);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::api
