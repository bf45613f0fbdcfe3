// Issue 24, item 4: one reply per request on every path (docs/service.md, "One reply per
// request"). A backend that throws — a std::exception, an int, a struct — and samples a raw DDS
// tool writes that no CAGE client would (invalid UTF-8, a NaN pose, lists over their limit but
// within the wire's bound, an empty pattern) each get exactly one reply, with a typed error, and
// the server keeps serving. Replies are counted on a raw reader in the default partition: the
// server answers a program without a reply partition there (docs/service.md, "Reply routing").
// Domain 191.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>
#include <thread>

#include "cage.h"
#include "cage/api/client.h"
#include "dds_util.h"
#include "test_util.h"
#include "wire.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
constexpr int kDomain = 191;

struct NotAnException {
  int code = 7;
};

// Throws what the task (or pattern, or grasp id) names; otherwise the FakeBackend's answer.
class ThrowingBackend : public testing::FakeBackend {
 public:
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& r) const override {
    if (r->task == "throw_int") throw 42;
    if (r->task == "throw_std") throw std::runtime_error("the model file vanished");
    if (r->task == "throw_struct") throw NotAnException{};
    return FakeBackend::Rank(r);
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& r, std::string_view id) const override {
    if (id == "throw") throw NotAnException{};
    return FakeBackend::Explain(r, id);
  }
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t, const kg::QueryBudget&) const override {
    if (pattern == "throw") throw 3.5;
    return kg::QueryResult{};
  }
};

// Every reply of one service read from the default partition, by request id.
template <typename Reply>
class RawReplies {
 public:
  explicit RawReplies(dds_entity_t reader) : reader_(reader) {}
  void Take() {
    void* samples[32] = {nullptr};
    dds_sample_info_t infos[32];
    dds_return_t n;
    while ((n = dds_take(reader_, samples, infos, 32, 32)) > 0) {
      for (int i = 0; i < n; ++i) {
        if (!infos[i].valid_data) continue;
        const auto& r = *static_cast<const Reply*>(samples[i]);
        ++count_[r.request_id];
        code_[r.request_id] = r.status.code;
        message_[r.request_id] = r.status.message ? r.status.message : "";
      }
      dds_return_loan(reader_, samples, n);
    }
  }
  int count(uint64_t id) const { return count_.count(id) ? count_.at(id) : 0; }
  StatusCode code(uint64_t id) const { return static_cast<StatusCode>(code_.at(id)); }
  const std::string& message(uint64_t id) const { return message_.at(id); }

 private:
  dds_entity_t reader_;
  std::map<uint64_t, int> count_;
  std::map<uint64_t, int32_t> code_;
  std::map<uint64_t, std::string> message_;
};

template <typename RqDesc>
std::pair<dds_entity_t, dds_entity_t> RawService(dds_entity_t p, const dds_topic_descriptor_t* rq, const char* rq_name,
                                                 const dds_topic_descriptor_t* rr, const char* rr_name) {
  const dds_entity_t rq_topic = dds_create_topic(p, rq, rq_name, nullptr, nullptr);
  const dds_entity_t rr_topic = dds_create_topic(p, rr, rr_name, nullptr, nullptr);
  auto rq_qos = internal::ServiceQos(internal::kRequestDepth);
  auto rr_qos = internal::ServiceQos(64);
  return {dds_create_writer(p, rq_topic, rq_qos.get(), nullptr), dds_create_reader(p, rr_topic, rr_qos.get(), nullptr)};
}

bool Matched(dds_entity_t writer, dds_entity_t reader) {
  dds_publication_matched_status_t pm{};
  dds_subscription_matched_status_t sm{};
  dds_get_publication_matched_status(writer, &pm);
  dds_get_subscription_matched_status(reader, &sm);
  return pm.current_count > 0 && sm.current_count > 0;
}

TEST(ReplyContract, ThrowingBackendsAndMalformedSamplesGetExactlyOneTypedReplyEach) {
  ThrowingBackend backend;
  auto server = Server::Start(backend, {.dds = testing::Loopback(kDomain)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();

  auto participant = internal::Participant::Create(testing::Loopback(kDomain));
  ASSERT_TRUE(participant.ok()) << participant.status().ToString();
  const dds_entity_t p = participant->get();
  const auto [rank_w, rank_r] = RawService<void>(p, &cage_idl_RankRequest_desc, internal::kRankRequestTopic,
                                                 &cage_idl_RankReply_desc, internal::kRankReplyTopic);
  const auto [explain_w, explain_r] = RawService<void>(p, &cage_idl_ExplainRequest_desc, internal::kExplainRequestTopic,
                                                       &cage_idl_ExplainReply_desc, internal::kExplainReplyTopic);
  const auto [query_w, query_r] = RawService<void>(p, &cage_idl_GraphQueryRequest_desc, internal::kQueryRequestTopic,
                                                   &cage_idl_GraphQueryReply_desc, internal::kQueryReplyTopic);
  for (int i = 0; i < 200 && !(Matched(rank_w, rank_r) && Matched(explain_w, explain_r) && Matched(query_w, query_r));
       ++i) {
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(Matched(rank_w, rank_r) && Matched(explain_w, explain_r) && Matched(query_w, query_r));
  std::this_thread::sleep_for(300ms);  // the server's side of discovery too

  constexpr uint64_t kClient = 0x0c0ffee000000001ull;
  uint64_t next_id = 0;
  std::map<uint64_t, std::pair<std::string, StatusCode>> expected;  // request id -> (what, code)
  auto rank = [&](embeddings::RankRequest request, const std::string& what, StatusCode code) {
    internal::RankBodyWire body(request);
    cage_idl_RankRequest rq{};
    rq.client = kClient;
    rq.request_id = ++next_id;
    rq.body = body.body();
    ASSERT_EQ(dds_write(rank_w, &rq), DDS_RETCODE_OK) << what;
    expected[rq.request_id] = {what, code};
  };
  rank([] { auto r = testing::MugRequest(3); r.task = "throw_int"; return r; }(), "rank, backend throws an int",
       StatusCode::kInternal);
  rank([] { auto r = testing::MugRequest(3); r.task = "throw_std"; return r; }(), "rank, backend throws runtime_error",
       StatusCode::kInternal);
  rank([] { auto r = testing::MugRequest(3); r.task = "throw_struct"; return r; }(), "rank, backend throws a struct",
       StatusCode::kInternal);
  rank([] { auto r = testing::MugRequest(3); r.task = "pour\xff\xfe"; return r; }(), "rank, task not UTF-8",
       StatusCode::kInvalidArgument);
  rank([] { auto r = testing::MugRequest(3); r.grasps[1].position[2] = std::nan(""); return r; }(),
       "rank, a NaN position", StatusCode::kInvalidArgument);
  rank(testing::MugRequest(600), "rank, 600 grasps (over the limit, within the wire bound)", StatusCode::kOutOfRange);
  rank(testing::MugRequest(3), "rank, a good request after them", StatusCode::kOk);

  std::map<uint64_t, std::pair<std::string, StatusCode>> explain_expected, query_expected;
  {
    const auto request = testing::MugRequest(3);
    internal::RankBodyWire body(request);
    for (const char* grasp : {"throw", ""}) {
      cage_idl_ExplainRequest rq{};
      rq.client = kClient;
      rq.request_id = ++next_id;
      rq.body = body.body();
      internal::CopyBounded(grasp, rq.grasp_id);
      ASSERT_EQ(dds_write(explain_w, &rq), DDS_RETCODE_OK);
      explain_expected[rq.request_id] = {std::string("explain, grasp '") + grasp + "'",
                                         grasp[0] ? StatusCode::kInternal : StatusCode::kInvalidArgument};
    }
  }
  for (const char* pattern : {"throw", ""}) {
    cage_idl_GraphQueryRequest rq{};
    rq.client = kClient;
    rq.request_id = ++next_id;
    internal::CopyBounded(pattern, rq.pattern);
    ASSERT_EQ(dds_write(query_w, &rq), DDS_RETCODE_OK);
    query_expected[rq.request_id] = {std::string("graph query '") + pattern + "'",
                                     pattern[0] ? StatusCode::kInternal : StatusCode::kInvalidArgument};
  }

  RawReplies<cage_idl_RankReply> rank_replies(rank_r);
  RawReplies<cage_idl_ExplainReply> explain_replies(explain_r);
  RawReplies<cage_idl_GraphQueryReply> query_replies(query_r);
  // Long enough for a second reply to any of them to arrive too.
  const auto end = std::chrono::steady_clock::now() + 2s;
  while (std::chrono::steady_clock::now() < end) {
    rank_replies.Take();
    explain_replies.Take();
    query_replies.Take();
    std::this_thread::sleep_for(20ms);
  }
  auto check = [](const auto& replies, const auto& wanted) {
    for (const auto& [id, w] : wanted) {
      ASSERT_EQ(replies.count(id), 1) << w.first << ": exactly one reply";
      EXPECT_EQ(replies.code(id), w.second) << w.first << ": " << replies.message(id);
      if (w.second == StatusCode::kInternal) {
        EXPECT_NE(replies.message(id).find("the server failed on this"), std::string::npos) << replies.message(id);
      }
    }
  };
  check(rank_replies, expected);
  check(explain_replies, explain_expected);
  check(query_replies, query_expected);
  EXPECT_NE(rank_replies.message(1).find("not a std::exception"), std::string::npos) << rank_replies.message(1);
  EXPECT_NE(rank_replies.message(2).find("the model file vanished"), std::string::npos) << rank_replies.message(2);

  // The client library sees the same: a typed error at once, not a timeout; then a good call.
  auto client = Client::Connect({.dds = testing::Loopback(kDomain), .validate_before_sending = false});
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  auto thrown = (*client)->Rank([] { auto r = testing::MugRequest(2); r.task = "throw_int"; return r; }(), 5s);
  ASSERT_FALSE(thrown.ok());
  EXPECT_EQ(thrown.status().code(), StatusCode::kInternal) << thrown.status().ToString();
  EXPECT_TRUE((*client)->Rank(testing::MugRequest(2), 5s).ok());
  EXPECT_EQ((*server)->stats().error_replies, 11u) << (*server)->stats().ToString();
}

}  // namespace
}  // namespace cage::api
