// JSON parsing and validation of rank requests (embeddings/src/rank_request.cc).
#include "cage/embeddings/rank_request.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace cage::embeddings {
namespace {

constexpr const char* kGood = R"({
  "task": "cage:pour", "state": "hot",
  "object": {"class": "mug", "material": "ceramic",
             "parts": [{"id": "body", "affordance": "contain", "material": "ceramic"},
                       {"id": "handle", "affordance": "handle"}]},
  "grasps": [{"id": "g0", "position": [0.1, 0, 0.05], "orientation": [1, 0, 0, 0], "part": "handle"},
             {"id": "g1", "position": [0, 0.1, 0.05], "orientation": [0, 0, 0, 1], "descriptor": [0.5, 1.5]}],
  "top_k": 1, "explain": true, "reject_threshold": 0.2
})";

RankRequest Good() {
  auto r = ParseRankRequestJson(kGood);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return *r;
}

TEST(RankRequestJson, ParsesEveryField) {
  RankRequest r = Good();
  EXPECT_EQ(r.task, "cage:pour");
  EXPECT_EQ(r.state, "hot");
  EXPECT_EQ(r.object.object_class, "mug");
  ASSERT_EQ(r.object.parts.size(), 2u);
  EXPECT_EQ(r.object.parts[1].affordance, "handle");
  EXPECT_EQ(r.object.parts[1].material, "");
  ASSERT_EQ(r.grasps.size(), 2u);
  EXPECT_EQ(r.grasps[0].part_id, "handle");
  EXPECT_DOUBLE_EQ(r.grasps[0].position[0], 0.1);
  EXPECT_EQ(r.grasps[1].descriptor, (std::vector<float>{0.5f, 1.5f}));
  EXPECT_EQ(r.top_k, 1);
  EXPECT_TRUE(r.explain);
  EXPECT_DOUBLE_EQ(r.reject_threshold, 0.2);
  EXPECT_TRUE(ValidateRankRequest(r).ok()) << ValidateRankRequest(r).ToString();
}

TEST(RankRequestJson, RoundTripsThroughJson) {
  RankRequest r = Good();
  auto again = ParseRankRequestJson(RankRequestToJson(r));
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(RankRequestToJson(*again), RankRequestToJson(r));
}

TEST(RankRequestJson, SyntaxErrorIsParseError) {
  auto r = ParseRankRequestJson("{\"task\": ");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kParseError);
}

TEST(RankRequestJson, WrongTypesNameTheField) {
  struct Case {
    const char* json;
    const char* field;
  } cases[] = {
      {R"({"object": {"class": "mug"}, "grasps": []})", "task"},
      {R"({"task": 3, "object": {"class": "mug"}, "grasps": []})", "task"},
      {R"({"task": "pour", "grasps": []})", "object"},
      {R"({"task": "pour", "object": {}, "grasps": []})", "object"},
      {R"({"task": "pour", "object": {"class": "mug"}})", "grasps"},
      {R"({"task": "pour", "object": {"class": "mug"}, "grasps": [{"position": [0,0,0]}]})", "grasps[0].id"},
      {R"({"task": "pour", "object": {"class": "mug"}, "grasps": [{"id": "a", "position": [0,0]}]})",
       "grasps[0].position"},
      {R"({"task": "pour", "object": {"class": "mug"}, "grasps": [{"id": "a", "orientation": [1,0,"x",0]}]})",
       "grasps[0].orientation[2]"},
      {R"({"task": "pour", "object": {"class": "mug", "parts": [{"id": "p"}]}, "grasps": []})",
       "object.parts[0].affordance"},
      {R"({"task": "pour", "object": {"class": "mug"}, "grasps": [], "top_k": "all"})", "top_k"},
      {R"({"task": "pour", "object": {"class": "mug"}, "grasps": [], "explain": 1})", "explain"},
      {R"([1, 2])", "request"},
  };
  for (const Case& c : cases) {
    auto r = ParseRankRequestJson(c.json);
    ASSERT_FALSE(r.ok()) << c.json;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.json;
    EXPECT_NE(r.status().message().find(c.field), std::string::npos) << r.status().message();
  }
}

TEST(ValidateRankRequest, RejectsEmptyAndOversizedGraspLists) {
  RankRequest r = Good();
  r.grasps.clear();
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kInvalidArgument);
  r = Good();
  r.grasps.resize(RequestLimits::kMaxGrasps + 1, r.grasps[0]);
  for (size_t i = 0; i < r.grasps.size(); ++i) r.grasps[i].id = "g" + std::to_string(i);
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kOutOfRange);
  r.grasps.resize(RequestLimits::kMaxGrasps);
  EXPECT_TRUE(ValidateRankRequest(r).ok());
}

TEST(ValidateRankRequest, RejectsNanAndNonUnitQuaternions) {
  RankRequest r = Good();
  r.grasps[1].orientation = {std::numeric_limits<double>::quiet_NaN(), 0, 0, 1};
  Status s = ValidateRankRequest(r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("grasps[1].orientation"), std::string::npos) << s.message();
  r = Good();
  r.grasps[0].orientation = {1, 1, 0, 0};
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kInvalidArgument);
  r = Good();
  r.grasps[0].position[2] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kInvalidArgument);
  r = Good();
  r.grasps[0].orientation = {0.9999, 0, 0, 0};  // within 1e-3 of unit
  EXPECT_TRUE(ValidateRankRequest(r).ok());
}

TEST(ValidateRankRequest, RejectsUnknownPartOfInlineObject) {
  RankRequest r = Good();
  r.grasps[0].part_id = "spout";
  Status s = ValidateRankRequest(r);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find("spout"), std::string::npos);
}

TEST(ValidateRankRequest, RejectsOversizedStringsPartsAndDescriptors) {
  RankRequest r = Good();
  r.task = std::string(RequestLimits::kMaxString + 1, 'x');
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kOutOfRange);
  r = Good();
  r.object.parts.resize(RequestLimits::kMaxParts + 1);
  for (size_t i = 0; i < r.object.parts.size(); ++i) r.object.parts[i] = {"p" + std::to_string(i), "handle", ""};
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kOutOfRange);
  r = Good();
  r.grasps[0].descriptor.assign(RequestLimits::kMaxDescriptor + 1, 0.f);
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kOutOfRange);
  r = Good();
  r.grasps[1].id = "g0";
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kInvalidArgument);
  r = Good();
  r.reject_threshold = 1.5;
  EXPECT_EQ(ValidateRankRequest(r).code(), StatusCode::kInvalidArgument);
}

TEST(RankReplyJson, RoundTripsTraces) {
  RankReply reply;
  reply.rejected = true;
  RankedGrasp g;
  g.id = "g1";
  g.rank = 1;
  g.p_suitable = 0.125;
  g.p_neutral = 0.25;
  g.p_not_suitable = 0.625;
  g.trace.summary = "because";
  g.trace.steps.push_back({"fact", "cage:a", "cage:b", "cage:c", 0.0, "a b c"});
  g.trace.steps.push_back({"wide", "", "", "", -1.5, "task=pour"});
  reply.grasps.push_back(g);
  reply.context_steps.push_back({"fact", "<request>", "cage:task", "cage:pour", 0.0, "asserted (request)"});
  reply.context_steps.push_back({"reject", "context", "reject_threshold", "0.300", 0.3, "rejected"});
  auto back = ParseRankReplyJson(RankReplyToJson(reply));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(RankReplyToJson(*back), RankReplyToJson(reply));
  EXPECT_TRUE(back->rejected);
  ASSERT_EQ(back->grasps[0].trace.steps.size(), 2u);
  EXPECT_DOUBLE_EQ(back->grasps[0].trace.steps[1].weight, -1.5);
  ASSERT_EQ(back->context_steps.size(), 2u);
  EXPECT_EQ(back->context_steps[0].predicate, "cage:task");
  EXPECT_DOUBLE_EQ(back->context_steps[1].weight, 0.3);
  // Without traces the document has no context_steps member (replies without explain unchanged).
  RankReply plain;
  plain.grasps.push_back(RankedGrasp{.id = "g1", .rank = 1});
  EXPECT_EQ(RankReplyToJson(plain).find("context_steps"), std::string::npos);
  EXPECT_EQ(ParseRankReplyJson(R"({"grasps": [], "context_steps": 3})").status().code(), StatusCode::kInvalidArgument);
}

// Issue 17, rows 2 and 3: one meaning for every input.
TEST(RankRequestJson, UnknownFieldsAndDuplicateKeysAreErrorsNamingThem) {
  std::string typo = kGood;
  typo.replace(typo.find("reject_threshold"), 16, "reject_treshold");
  auto t = ParseRankRequestJson(typo);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(t.status().message().find("reject_treshold: unknown field"), std::string::npos) << t.status().message();
  EXPECT_NE(t.status().message().find("reject_threshold"), std::string::npos) << "lists the known fields";
  auto nested = ParseRankRequestJson(R"({"task": "pour", "object": {"class": "mug", "colour": "red"}, "grasps": []})");
  ASSERT_FALSE(nested.ok());
  EXPECT_NE(nested.status().message().find("object.colour: unknown field"), std::string::npos) << nested.status().message();
  auto grasp = ParseRankRequestJson(R"({"task": "pour", "object": {"class": "mug"}, "grasps": [{"id": "a", "pose": [1]}]})");
  ASSERT_FALSE(grasp.ok());
  EXPECT_NE(grasp.status().message().find("grasps[0].pose: unknown field"), std::string::npos) << grasp.status().message();

  auto twice = ParseRankRequestJson(R"({"task": "pour", "task": "handover", "object": {"class": "mug"}, "grasps": []})");
  ASSERT_FALSE(twice.ok());
  EXPECT_EQ(twice.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(twice.status().message(), "task: duplicate key (each field may appear once)");
  auto deep = ParseRankRequestJson(
      R"({"task": "pour", "object": {"class": "mug"}, "grasps": [{"id": "a"}, {"id": "b", "part": "x", "part": "y"}]})");
  ASSERT_FALSE(deep.ok());
  EXPECT_EQ(deep.status().message(), "grasps[].part: duplicate key (each field may appear once)");
  // The same key in two different objects is fine.
  EXPECT_TRUE(ParseRankRequestJson(R"({"task": "pour", "object": {"id": "cage:x"}, "grasps": [{"id": "a"}, {"id": "b"}]})").ok());
}

// Nesting is bounded before parsing (the parser kept a frame with its whole path per level:
// 80 KB of '[' took 1.9 GB). The limit is in the message; brackets inside strings do not count.
TEST(RankRequestJson, DeepNestingIsRefusedBeforeParsingNamingTheLimit) {
  const std::string limit = std::to_string(RequestLimits::kMaxJsonDepth);
  for (const std::string& deep : {std::string(200000, '['), std::string(100000, '{') + "\"a\":" ,
                                  R"({"task": "pour", "object": {"class": "mug"}, "grasps": )" + std::string(50000, '[')}) {
    auto r = ParseRankRequestJson(deep);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kOutOfRange) << r.status().ToString();
    EXPECT_NE(r.status().message().find("deeper than " + limit + " levels"), std::string::npos) << r.status().message();
    auto reply = ParseRankReplyJson(deep);
    ASSERT_FALSE(reply.ok());
    EXPECT_EQ(reply.status().code(), StatusCode::kOutOfRange) << reply.status().ToString();
  }
  // Exactly the limit parses (and fails later, on what the request means); one more does not.
  auto nest = [](size_t levels) { return std::string(levels, '[') + std::string(levels, ']'); };
  auto at_limit = ParseRankRequestJson(nest(RequestLimits::kMaxJsonDepth));
  ASSERT_FALSE(at_limit.ok());
  EXPECT_EQ(at_limit.status().message(), "request: expected a JSON object");
  auto over = ParseRankRequestJson(nest(RequestLimits::kMaxJsonDepth + 1));
  ASSERT_FALSE(over.ok());
  EXPECT_EQ(over.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(over.status().message().find("at byte " + limit), std::string::npos) << over.status().message();
  // Brackets in strings (escaped quotes too) are text, not nesting.
  std::string in_string = std::string(R"({"task": "pour\"[[[)") + std::string(100, '[') + R"(", "object": {"class": "mug"}, "grasps": []})";
  auto text = ParseRankRequestJson(in_string);
  EXPECT_TRUE(text.ok()) << text.status().ToString();
  // A duplicate key deep inside still names its path (built only when reported).
  auto dup = ParseRankRequestJson(
      R"({"task": "pour", "object": {"class": "mug", "parts": [{"id": "a", "affordance": "x", "id": "b"}]}, "grasps": []})");
  ASSERT_FALSE(dup.ok());
  EXPECT_EQ(dup.status().message(), "object.parts[].id: duplicate key (each field may appear once)");
}

TEST(RankRequestJson, NulAndInvalidUtf8AreRefusedNamingTheField) {
  // JSON may escape a NUL (\u0000): the parsed string holds it, and validation refuses it.
  std::string nul = kGood;
  nul.replace(nul.find("\"cage:pour\""), 11, R"("handover\u0000junk")");
  auto r = ParseRankRequestJson(nul);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const Status s = ValidateRankRequest(*r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "task: contains a NUL byte at byte 8 (text must be UTF-8 without NUL bytes)");
  // Ids that differ only after a NUL: a NUL error, not "duplicate id" (as over DDS before).
  RankRequest ids = Good();
  ids.grasps[0].id = std::string("a\0x", 3);
  ids.grasps[1].id = std::string("a\0y", 3);
  EXPECT_EQ(ValidateRankRequest(ids).message(),
            "grasps[0].id: contains a NUL byte at byte 1 (text must be UTF-8 without NUL bytes)");
  RankRequest utf = Good();
  utf.object.parts[1].affordance = "hand\xffle";
  EXPECT_EQ(ValidateRankRequest(utf).message(),
            "object.parts[1].affordance: contains bytes that are not valid UTF-8 at byte 4 (text must be UTF-8 without NUL bytes)");
  // Raw invalid UTF-8 in a request file is already a JSON syntax error.
  std::string raw = kGood;
  raw.replace(raw.find("ceramic"), 7, "cer\xff" "mic");
  EXPECT_EQ(ParseRankRequestJson(raw).status().code(), StatusCode::kParseError);
}

// Found by fuzz_wire: a reply whose text is not UTF-8 (a foreign server's) made
// RankReplyToJson throw (cage rank --json aborted); invalid bytes are now replaced.
TEST(RankReplyJson, InvalidUtf8TextDoesNotThrow) {
  RankReply reply;
  RankedGrasp g;
  g.id = "g\xff";
  g.trace.summary = "bad \xc3 text";
  reply.grasps.push_back(g);
  const std::string json = RankReplyToJson(reply);
  EXPECT_NE(json.find("\"id\": \"g\xef\xbf\xbd\""), std::string::npos) << json;  // U+FFFD
  EXPECT_TRUE(ParseRankReplyJson(json).ok());
}

}  // namespace
}  // namespace cage::embeddings
