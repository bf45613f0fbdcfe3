// Conversions between the C structs idlc generates from api/idl/cage.idl and the C++ request
// and reply types of cage::embeddings (internal to cage_api).
//
// Writing: the *Wire holders build a C sample whose sequences point into vectors the holder
// owns and whose unbounded strings point into the holder or the C++ source object (which must
// outlive the write); `_release` is false everywhere, so such a sample is never freed by DDS.
// Bounded strings are copied (truncated at the bound: callers validate first). Trace strings
// go into the reply's text pool (TextPool).
// Reading: From*() copy a (loaned) sample into C++ values.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "cage.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/query.h"
#include "cage/kg/status.h"

namespace cage::api::internal {

class RankBodyWire {
 public:
  explicit RankBodyWire(const embeddings::RankRequest& request);
  const cage_idl_RankBody& body() const { return body_; }

 private:
  cage_idl_RankBody body_{};
  std::vector<cage_idl_Part> parts_;
  std::vector<cage_idl_Grasp> grasps_;
};
embeddings::RankRequest FromWire(const cage_idl_RankBody& body);

// The text pool of one reply: every trace string is appended once and named on the wire by
// (offset, length) in bytes, so a traced reply is one buffer, not five strings per step.
class TextPool {
 public:
  // Appends `s`; writes its offset and length to span[0], span[1].
  void Add(const std::string& s, uint32_t* span);
  // Appends at most RequestLimits::kMaxTraceSteps steps to `out`.
  void AddSteps(const std::vector<embeddings::TraceStep>& steps, std::vector<cage_idl_TraceStep>* out);
  void Reserve(size_t bytes) { text_.reserve(bytes); }
  // The pool as a sequence pointing into this object (valid until the next Add).
  dds_sequence_octet sequence() const;

 private:
  std::string text_;
};

// Reads spans back; a span outside the pool is kDataLoss (a malformed reply).
class TextReader {
 public:
  explicit TextReader(const dds_sequence_octet& pool) : pool_(pool) {}
  Status Get(const uint32_t* span, std::string* out) const;
  // The span's text inside the pool (valid while the pool is).
  Status View(const uint32_t* span, std::string_view* out) const;
  Status Steps(const dds_sequence_cage_idl_TraceStep& steps, std::vector<embeddings::TraceStep>* out) const;

 private:
  const dds_sequence_octet& pool_;
};

class RankReplyWire {
 public:
  // `status` not ok: an error reply (the reply's other fields are empty).
  RankReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                const embeddings::RankReply* reply);
  const cage_idl_RankReply& sample() const { return sample_; }

 private:
  std::string message_;
  cage_idl_RankReply sample_{};
  TextPool pool_;
  std::vector<cage_idl_TraceStep> context_steps_;
  std::vector<cage_idl_TraceStep> steps_;  // every grasp's steps, one after the other
  std::vector<cage_idl_RankedGrasp> grasps_;
};
StatusOr<embeddings::RankReply> FromWire(const cage_idl_RankReply& reply);

class ExplainReplyWire {
 public:
  ExplainReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                   const embeddings::ExplainReply* reply);
  const cage_idl_ExplainReply& sample() const { return sample_; }

 private:
  std::string message_;
  cage_idl_ExplainReply sample_{};
  TextPool pool_;
  std::vector<cage_idl_TraceStep> steps_;
};
StatusOr<embeddings::ExplainReply> FromWire(const cage_idl_ExplainReply& reply);

class QueryReplyWire {
 public:
  QueryReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                 const kg::QueryResult* result);
  const cage_idl_GraphQueryReply& sample() const { return sample_; }

 private:
  std::string message_;
  cage_idl_GraphQueryReply sample_{};
  // cage_idl_Name is a char array, which a vector cannot hold: same layout in a struct.
  struct NameBuf {
    cage_idl_Name text;
  };
  std::vector<NameBuf> variables_;
  std::vector<cage_idl_Row> rows_;
  std::vector<std::vector<cage_idl_Cell>> cells_;
  std::vector<std::vector<std::string>> lexical_;
};
// Rebuilds the terms (kParseError if a literal does not parse).
StatusOr<kg::QueryResult> FromWire(const cage_idl_GraphQueryReply& reply);

// Status on the wire: code + message (message points into `message`).
void ToWire(const Status& status, const std::string& message, cage_idl_Status* out);
Status FromWire(const cage_idl_Status& status);

// What the IDL bounds cannot carry (strings over RequestLimits::kMaxString, lists over twice
// their limit): kOutOfRange naming the field and its limit. Lists between the limit and the
// wire bound travel, and the server answers them with the same typed error.
Status CheckWireBounds(const embeddings::RankRequest& request);

// Copies at most the bound into a fixed char array (always NUL-terminated).
template <size_t N>
void CopyBounded(const std::string& from, char (&to)[N]) {
  const size_t n = from.size() < N - 1 ? from.size() : N - 1;
  from.copy(to, n);
  to[n] = '\0';
}

}  // namespace cage::api::internal
