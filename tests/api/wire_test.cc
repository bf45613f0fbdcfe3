// The wire conversions of api/src/wire.h without DDS: a reply built for writing reads back as
// the same C++ reply, a span outside the text pool is a typed error, and the request bounds.
#include "wire.h"

#include <gtest/gtest.h>

#include "test_util.h"

namespace cage::api::internal {
namespace {

// Its trace strings lie in a TraceText of several blocks (16 bytes first) and in literals.
embeddings::RankReply TracedReply() {
  embeddings::RankReply reply;
  auto text = std::make_shared<embeddings::TraceText>(16);
  reply.text = text;
  reply.rejected = true;
  reply.context_steps.push_back({"fact", "<request>", "cage:task", "cage:pour", 0.0, "asserted (request)"});
  reply.context_steps.push_back({"reject", "context", "reject_threshold", "0.300", 0.3, "every grasp ..."});
  for (int i = 0; i < 3; ++i) {
    embeddings::RankedGrasp g{.id = "g" + std::to_string(i), .rank = i + 1, .p_suitable = 0.1 * i,
                              .p_neutral = 0.2, .p_not_suitable = 0.7 - 0.1 * i};
    g.trace.summary = text->Cat({"grasp ", g.id, ": a summary long enough not to fit a short string"});
    g.trace.steps.push_back({"wide", text->Add("task=pour"), "suitable vs others", "", -1.25, "-1.25 to logit(suitable)"});
    g.trace.text = text;
    g.trace.steps.push_back({"part", "handle", "handle", "", 0.5, ""});  // empty strings survive too
    g.has_pose = i != 2;  // a stored grasp without a pose travels as one
    g.position = {0.1 * i, -0.2, 0.3};
    g.orientation = {0.5, 0.5, -0.5, 0.5};
    g.frame = i == 0 ? "world" : "";
    g.part = i == 1 ? "cage:perceived_mug_1_part_handle" : "";  // a grasp's part, or none known
    reply.grasps.push_back(std::move(g));
  }
  reply.model_version = "0123456789abcdef@2026-12-15T19:41:31.123Z";
  return reply;
}

TEST(Wire, RankReplyReadsBackAsWritten) {
  const embeddings::RankReply reply = TracedReply();
  RankReplyWire wire(7, 11, Status::Ok(), &reply);
  EXPECT_EQ(wire.sample().client, 7u);
  EXPECT_EQ(wire.sample().request_id, 11u);
  EXPECT_EQ(wire.sample().context_steps._length, 2u);
  auto back = FromWire(wire.sample());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(embeddings::RankReplyToJson(*back), embeddings::RankReplyToJson(reply));
  ASSERT_EQ(back->grasps.size(), 3u);
  EXPECT_EQ(back->grasps[1].part, "cage:perceived_mug_1_part_handle");
  EXPECT_EQ(back->grasps[0].part, "");
}

TEST(Wire, AReplyWhoseTextIsOneBlockIsSentAsItIs) {
  // What the ranker builds: every trace string in one block of the reply's text, no frames.
  embeddings::RankReply reply;
  auto text = std::make_shared<embeddings::TraceText>(4096);
  const std::string_view fact = text->Add("fact"), subject = text->Add("<request>");
  reply.context_steps.push_back({fact, subject, text->Add("cage:task"), text->Add("cage:pour"), 0.0, {}});
  reply.text = text;
  embeddings::RankedGrasp g{.id = "g0", .rank = 1};
  g.trace.steps.push_back({fact, subject, text->Add("cage:onPart"), text->Add("<handle>"), 0.0, text->Add("asserted")});
  g.trace.summary = text->Add("handle on a mug");
  g.trace.text = text;
  reply.grasps.push_back(g);
  ASSERT_EQ(text->blocks(), 1u);
  RankReplyWire wire(7, 11, Status::Ok(), &reply);
  EXPECT_EQ(reinterpret_cast<const char*>(wire.sample().text._buffer), text->block(0).data()) << "no copy";
  EXPECT_EQ(wire.sample().text._length, text->size());
  // A string said twice is sent once: both steps name the same bytes.
  const cage_idl_TraceStep& a = wire.sample().context_steps._buffer[0];
  const cage_idl_TraceStep& b = wire.sample().grasps._buffer[0].steps._buffer[0];
  EXPECT_EQ(a.spans[0], b.spans[0]);
  EXPECT_EQ(a.spans[2], b.spans[2]);
  auto back = FromWire(wire.sample());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(embeddings::RankReplyToJson(*back), embeddings::RankReplyToJson(reply));
  // The reply read back holds one copy of the pool, shared by its traces.
  ASSERT_TRUE(back->text);
  EXPECT_EQ(back->text, back->grasps[0].trace.text);
  EXPECT_EQ(back->text->size(), text->size());
}

TEST(Wire, ExplainReplyReadsBackAsWritten) {
  const embeddings::ExplainReply explained{TracedReply().grasps[0], "0123456789abcdef@2026-12-15T19:41:31.123Z"};
  ExplainReplyWire wire(7, 12, Status::Ok(), &explained);
  auto back = FromWire(wire.sample());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  embeddings::RankReply a, b;
  a.grasps = {back->grasp};
  b.grasps = {explained.grasp};
  EXPECT_EQ(embeddings::RankReplyToJson(a), embeddings::RankReplyToJson(b));
  EXPECT_EQ(back->model_version, explained.model_version);
  EXPECT_EQ(back->grasp.frame, "world");
  ExplainReplyWire error(7, 13, NotFoundError("no such grasp"), nullptr);
  EXPECT_EQ(FromWire(error.sample().status).code(), StatusCode::kNotFound);
}

TEST(Wire, SpanOutsideTheTextPoolIsDataLoss) {
  const embeddings::RankReply reply = TracedReply();
  RankReplyWire wire(7, 11, Status::Ok(), &reply);
  cage_idl_RankReply sample = wire.sample();  // shallow copy: same buffers
  std::vector<cage_idl_TraceStep> steps(sample.grasps._buffer[0].steps._buffer,
                                        sample.grasps._buffer[0].steps._buffer + sample.grasps._buffer[0].steps._length);
  steps[0].spans[9] = sample.text._length + 1;  // the text's length runs past the pool
  std::vector<cage_idl_RankedGrasp> grasps(sample.grasps._buffer, sample.grasps._buffer + sample.grasps._length);
  grasps[0].steps._buffer = steps.data();
  sample.grasps._buffer = grasps.data();
  auto back = FromWire(sample);
  ASSERT_FALSE(back.ok());
  EXPECT_EQ(back.status().code(), StatusCode::kDataLoss) << back.status().ToString();
  steps[0].spans[9] = 0;
  steps[0].spans[8] = 0xffffffffu;  // offset + length overflows 32 bits: still caught
  steps[0].spans[9] = 2;
  EXPECT_EQ(FromWire(sample).status().code(), StatusCode::kDataLoss);
}

// Found by fuzz_wire (tests/fuzz/corpus/fuzz_wire/query_row_short): a reply row with fewer
// cells than variables was accepted, and QueryResult::ToJson read past the row's end.
TEST(Wire, QueryReplyRowsMustHaveOneCellPerVariable) {
  cage_idl_Name names[2] = {"a", "b"};
  char lexical[] = "https://w3id.org/cage/ns#mug";
  cage_idl_Cell cells[2] = {};
  for (auto& c : cells) c.lexical = lexical;
  cage_idl_Row row{};
  row.cells._buffer = cells;
  cage_idl_GraphQueryReply reply{};
  reply.status.message = const_cast<char*>("");
  reply.variables._buffer = names;
  reply.variables._length = reply.variables._maximum = 2;
  reply.rows._buffer = &row;
  reply.rows._length = reply.rows._maximum = 1;
  for (uint32_t n : {0u, 1u, 2u}) {
    row.cells._length = row.cells._maximum = n;
    auto out = FromWire(reply);
    if (n == 2) {
      ASSERT_TRUE(out.ok()) << out.status().ToString();
      ASSERT_EQ(out->rows.size(), 1u);
      EXPECT_EQ(out->rows[0].size(), 2u);
      EXPECT_NE(out->ToJson().find("\"b\": \"cage:mug\""), std::string::npos) << out->ToJson();
    } else {
      ASSERT_FALSE(out.ok()) << n << " cells";
      EXPECT_EQ(out.status().code(), StatusCode::kDataLoss);
      EXPECT_EQ(out.status().message(),
                "malformed graph query reply: row 1 has " + std::to_string(n) + " cells for 2 variables");
    }
  }
}

TEST(Wire, RequestListsMayExceedTheirLimitUpToTwice) {
  using embeddings::RequestLimits;
  auto over_limit = testing::MugRequest(RequestLimits::kMaxGrasps + 88);
  EXPECT_TRUE(CheckWireBounds(over_limit).ok()) << "travels; the server answers out_of_range";
  EXPECT_EQ(embeddings::ValidateRankRequest(over_limit).code(), StatusCode::kOutOfRange);
  auto beyond = testing::MugRequest(2 * RequestLimits::kMaxGrasps + 1);
  EXPECT_EQ(CheckWireBounds(beyond).code(), StatusCode::kOutOfRange);
  auto long_id = testing::MugRequest(1);
  long_id.grasps[0].id.assign(RequestLimits::kMaxString + 1, 'x');
  EXPECT_EQ(CheckWireBounds(long_id).code(), StatusCode::kOutOfRange);
  auto nul = testing::MugRequest(3);
  nul.grasps[2].part_id = std::string("hand\0le", 7);
  EXPECT_EQ(CheckWireBounds(nul).code(), StatusCode::kInvalidArgument);
  // One wording: what the client refuses to write is worded as the server's validation words it.
  for (const auto* r : {&beyond, &long_id, &nul}) {
    const Status wire = CheckWireBounds(*r), valid = embeddings::ValidateRankRequest(*r);
    ASSERT_FALSE(valid.ok());
    EXPECT_EQ(wire.ToString(), valid.ToString());
  }
  // The request body reads back field for field.
  const auto request = testing::MugRequest(5, true);
  RankBodyWire body(request);
  EXPECT_EQ(embeddings::RankRequestToJson(FromWire(body.body())), embeddings::RankRequestToJson(request));
}

}  // namespace
}  // namespace cage::api::internal
