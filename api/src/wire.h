// Conversions between the C structs idlc generates from api/idl/cage.idl and the C++ request
// and reply types of cage::embeddings (internal to cage_api).
//
// Writing: the *Wire holders build a C sample whose sequences point into vectors the holder
// owns and whose unbounded strings point into the holder or the C++ source object (which must
// outlive the write); `_release` is false everywhere, so such a sample is never freed by DDS.
// Bounded strings are copied (truncated at the bound: callers validate first). Trace strings
// go into the reply's text pool (TextPool), which is the reply's TraceText itself where it can be.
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

// The key of a client's replies (cage.idl: REPLY_SLOTS buckets of client ids).
inline uint16_t ReplySlot(uint64_t client) { return static_cast<uint16_t>(client % cage_idl_REPLY_SLOTS); }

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

// The text pool of one reply: every trace string is named on the wire by (offset, length) in
// bytes into one buffer. The strings that lie in the reply's TraceText are named where they
// lie: its bytes are the pool (sent as they are when the text is one block). Other strings
// (literals, another text) are copied in after them.
class TextPool {
 public:
  // `main`: the text the reply's views lie in (may be null); it must outlive the pool.
  explicit TextPool(const embeddings::TraceText* main = nullptr);
  // Names `s`: writes its offset and length to span[0], span[1].
  void Add(std::string_view s, uint32_t* span);
  // Appends at most RequestLimits::kMaxTraceSteps steps to `out`.
  void AddSteps(const std::vector<embeddings::TraceStep>& steps, std::vector<cage_idl_TraceStep>* out);
  // After the last Add: the pool as a sequence pointing into this object or `main`.
  dds_sequence_octet sequence();

 private:
  const embeddings::TraceText* main_;
  size_t main_size_;
  std::string extra_;   // the strings outside main_, after its bytes
  std::string joined_;  // main_'s blocks and extra_ as one buffer, when needed
};

// Reads spans back as views into one copy of the pool (a TraceText the reply's traces share);
// a span outside the pool is kDataLoss (a malformed reply).
class TextReader {
 public:
  explicit TextReader(const dds_sequence_octet& pool);
  Status Get(const uint32_t* span, std::string* out) const;
  // The span's text in the copy.
  Status View(const uint32_t* span, std::string_view* out) const;
  Status Steps(const dds_sequence_cage_idl_TraceStep& steps, std::vector<embeddings::TraceStep>* out) const;
  // The copy the views point into (null for an empty pool).
  const std::shared_ptr<const embeddings::TraceText>& text() const { return text_; }

 private:
  std::shared_ptr<const embeddings::TraceText> text_;
  std::string_view pool_;
  uint32_t length_ = 0;  // the pool's length as the sample gives it
  bool missing_ = false;  // a non-empty pool without a buffer
};

class RankReplyWire {
 public:
  // `status` not ok: an error reply (the reply's other fields are empty).
  RankReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                const embeddings::RankReply* reply);
  const cage_idl_RankReply& sample() const { return sample_; }
  cage_idl_RankReply& sample() { return sample_; }

 private:
  std::string message_;
  cage_idl_RankReply sample_{};
  std::shared_ptr<const embeddings::TraceText> text_;  // keeps the pool's main text alive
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
  cage_idl_ExplainReply& sample() { return sample_; }

 private:
  std::string message_;
  cage_idl_ExplainReply sample_{};
  std::shared_ptr<const embeddings::TraceText> text_;
  TextPool pool_;
  std::vector<cage_idl_TraceStep> steps_;
};
StatusOr<embeddings::ExplainReply> FromWire(const cage_idl_ExplainReply& reply);

class QueryReplyWire {
 public:
  QueryReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                 const kg::QueryResult* result);
  const cage_idl_GraphQueryReply& sample() const { return sample_; }
  cage_idl_GraphQueryReply& sample() { return sample_; }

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

// About the serialised (CDR) size of a reply sample in bytes: its text pool, 48 bytes per trace
// step, its strings and fixed fields. What the reply memory budget counts (reply_routes.h).
size_t ApproxBytes(const cage_idl_RankReply& reply);
size_t ApproxBytes(const cage_idl_ExplainReply& reply);
size_t ApproxBytes(const cage_idl_GraphQueryReply& reply);

// Status on the wire: code + message (message points into `message`).
void ToWire(const Status& status, const std::string& message, cage_idl_Status* out);
Status FromWire(const cage_idl_Status& status);

// What the IDL cannot carry as it is (a NUL, strings over RequestLimits::kMaxString, lists
// over twice their limit): ValidateRankRequest's error for the request, in its one wording.
// Lists between the limit and the wire bound travel, and the server answers them with the same
// error.
Status CheckWireBounds(const embeddings::RankRequest& request);

// What the server makes of a request's body as it takes it: FromWire, then the one validation
// (embeddings::ValidRankRequest::Check). An explain request's grasp id is checked too, as a
// request string ("grasp_id: ..."). The backend gets the result and checks nothing again.
StatusOr<embeddings::ValidRankRequest> TakeRankRequest(const cage_idl_RankBody& body);
// `versus_id` ("" = no contrast) is checked as an optional request string ("versus_id: ...").
StatusOr<embeddings::ValidRankRequest> TakeExplainRequest(const cage_idl_RankBody& body, std::string_view grasp_id,
                                                          std::string_view versus_id = {});

// Copies at most the bound into a fixed char array (always NUL-terminated).
template <size_t N>
void CopyBounded(const std::string& from, char (&to)[N]) {
  const size_t n = from.size() < N - 1 ? from.size() : N - 1;
  from.copy(to, n);
  to[n] = '\0';
}

}  // namespace cage::api::internal
