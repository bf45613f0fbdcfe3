// The wire decoder (api/src/wire.cc): what the client and server make of whatever samples DDS
// delivers — a reply's trace spans into its text pool, query cells rebuilt into terms, and a
// request body read and validated. Samples are built field by field from the input, as a
// foreign DDS writer could send them. Invariant: every span the decoder accepts lies inside
// the pool; nothing crashes.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cage/embeddings/rank_request.h"
#include "fuzz_util.h"
#include "wire.h"

namespace {

using namespace cage;

template <size_t N>
void Fill(FuzzedDataProvider& in, char (&out)[N]) {
  const std::string s = in.ConsumeRandomLengthString(N - 1);
  api::internal::CopyBounded(s, out);
}

cage_idl_TraceStep Step(FuzzedDataProvider& in, uint32_t pool) {
  cage_idl_TraceStep s{};
  for (uint32_t& span : s.spans) span = in.ConsumeBool() ? in.ConsumeIntegralInRange<uint32_t>(0, pool + 2) : in.ConsumeIntegral<uint32_t>();
  s.weight = in.ConsumeFloatingPoint<double>();
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzedDataProvider in(data, size);
  const int kind = in.ConsumeIntegralInRange(0, 3);
  std::string pool = in.ConsumeRandomLengthString(4096);
  const uint32_t pool_size = static_cast<uint32_t>(pool.size());
  dds_sequence_octet text{};
  text._length = text._maximum = pool_size;
  text._buffer = pool.empty() ? nullptr : reinterpret_cast<uint8_t*>(pool.data());
  std::vector<cage_idl_TraceStep> steps;
  for (int i = in.ConsumeIntegralInRange(0, 80); i > 0; --i) steps.push_back(Step(in, pool_size));
  auto seq = [&](auto* s, auto& v) {
    s->_length = s->_maximum = static_cast<uint32_t>(v.size());
    s->_buffer = v.empty() ? nullptr : v.data();
    s->_release = false;
  };
  std::string message = in.ConsumeRandomLengthString(64);
  if (kind == 0) {
    cage_idl_RankReply reply{};
    reply.status.code = in.ConsumeIntegral<int32_t>();
    reply.status.message = message.data();
    reply.rejected = in.ConsumeBool();
    seq(&reply.context_steps, steps);
    std::vector<cage_idl_RankedGrasp> grasps(in.ConsumeIntegralInRange(0, 8));
    std::vector<std::vector<cage_idl_TraceStep>> own(grasps.size());
    for (size_t i = 0; i < grasps.size(); ++i) {
      Fill(in, grasps[i].id);
      grasps[i].rank = in.ConsumeIntegral<int32_t>();
      grasps[i].p_suitable = in.ConsumeFloatingPoint<double>();
      for (int k = in.ConsumeIntegralInRange(0, 4); k > 0; --k) own[i].push_back(Step(in, pool_size));
      seq(&grasps[i].steps, own[i]);
      grasps[i].summary[0] = in.ConsumeIntegral<uint32_t>();
      grasps[i].summary[1] = in.ConsumeIntegralInRange<uint32_t>(0, pool_size + 1);
    }
    seq(&reply.grasps, grasps);
    reply.text = text;
    fuzz::CheckError(api::internal::FromWire(reply.status), /*internal_allowed=*/true);
    auto out = api::internal::FromWire(reply);
    fuzz::CheckError(out.status());
    if (out.ok()) {
      size_t chars = 0;
      for (const auto& s : out->context_steps) chars += s.kind.size() + s.subject.size() + s.text.size();
      FUZZ_CHECK(out->grasps.size() == grasps.size(), "grasps lost");
      (void)chars;
      (void)embeddings::RankReplyToJson(*out);
    }
  } else if (kind == 1) {
    cage_idl_ExplainReply reply{};
    reply.status.message = message.data();
    Fill(in, reply.grasp.id);
    seq(&reply.grasp.steps, steps);
    reply.grasp.summary[0] = in.ConsumeIntegral<uint32_t>();
    reply.grasp.summary[1] = in.ConsumeIntegral<uint32_t>();
    reply.text = text;
    auto out = api::internal::FromWire(reply);
    fuzz::CheckError(out.status());
  } else if (kind == 2) {
    cage_idl_GraphQueryReply reply{};
    reply.status.message = message.data();
    std::vector<cage_idl_Name> names(in.ConsumeIntegralInRange(0, 4));
    for (auto& n : names) Fill(in, n);
    reply.variables._length = reply.variables._maximum = static_cast<uint32_t>(names.size());
    reply.variables._buffer = names.empty() ? nullptr : names.data();
    std::vector<std::vector<std::string>> lexical(in.ConsumeIntegralInRange(0, 8));
    std::vector<std::vector<cage_idl_Cell>> cells(lexical.size());
    std::vector<cage_idl_Row> rows(lexical.size());
    for (size_t r = 0; r < rows.size(); ++r) {
      const int n = in.ConsumeIntegralInRange(0, 4);
      lexical[r].reserve(n);
      for (int c = 0; c < n; ++c) {
        lexical[r].push_back(in.ConsumeRandomLengthString(128));
        cage_idl_Cell cell{};
        cell.lexical = lexical[r].back().data();
        const int dt = in.ConsumeIntegralInRange(0, 5);
        const char* types[] = {"", "http://www.w3.org/2001/XMLSchema#integer", "http://www.w3.org/2001/XMLSchema#double",
                               "http://www.w3.org/2001/XMLSchema#string", "https://w3id.org/cage/ns#floatVector", "x"};
        api::internal::CopyBounded(dt == 5 ? in.ConsumeRandomLengthString(64) : std::string(types[dt]), cell.datatype);
        cells[r].push_back(cell);
      }
      seq(&rows[r].cells, cells[r]);
    }
    seq(&reply.rows, rows);
    auto out = api::internal::FromWire(reply);
    fuzz::CheckError(out.status());
    if (out.ok()) (void)out->ToJson();
  } else {
    cage_idl_RankBody body{};
    Fill(in, body.context.task);
    Fill(in, body.context.state);
    Fill(in, body.context.object.id);
    Fill(in, body.context.object.object_class);
    std::vector<cage_idl_Part> parts(in.ConsumeIntegralInRange(0, 4));
    for (auto& p : parts) {
      Fill(in, p.id);
      Fill(in, p.affordance);
    }
    seq(&body.context.object.parts, parts);
    std::vector<cage_idl_Grasp> grasps(in.ConsumeIntegralInRange(0, 6));
    std::vector<std::vector<float>> descriptors(grasps.size());
    for (size_t i = 0; i < grasps.size(); ++i) {
      Fill(in, grasps[i].id);
      Fill(in, grasps[i].part_id);
      for (double& x : grasps[i].position) x = in.ConsumeFloatingPoint<double>();
      for (double& x : grasps[i].orientation) x = in.ConsumeFloatingPoint<double>();
      for (int k = in.ConsumeIntegralInRange(0, 8); k > 0; --k) descriptors[i].push_back(in.ConsumeFloatingPoint<float>());
      seq(&grasps[i].descriptor, descriptors[i]);
    }
    seq(&body.grasps, grasps);
    body.top_k = in.ConsumeIntegral<int32_t>();
    body.reject_threshold = in.ConsumeFloatingPoint<double>();
    const embeddings::RankRequest request = api::internal::FromWire(body);
    fuzz::CheckError(embeddings::ValidateRankRequest(request));
    fuzz::CheckError(api::internal::CheckWireBounds(request));
    (void)embeddings::RankRequestToJson(request);
  }
  return 0;
}
