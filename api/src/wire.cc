#include "wire.h"

#include <algorithm>
#include <cstring>

namespace cage::api::internal {

using embeddings::RequestLimits;

// The IDL bounds are RequestLimits (one place, two spellings).
static_assert(cage_idl_MAX_GRASPS == RequestLimits::kMaxGrasps);
static_assert(cage_idl_MAX_PARTS == RequestLimits::kMaxParts);
static_assert(cage_idl_MAX_DESCRIPTOR == RequestLimits::kMaxDescriptor);
static_assert(cage_idl_MAX_STRING == RequestLimits::kMaxString);
static_assert(cage_idl_MAX_TRACE_STEPS == RequestLimits::kMaxTraceSteps);
static_assert(cage_idl_MAX_QUERY_ROWS == RequestLimits::kMaxQueryRows);
static_assert(cage_idl_MAX_QUERY_TEXT == RequestLimits::kMaxQueryText);

namespace {

char* Str(const std::string& s) { return const_cast<char*>(s.c_str()); }
std::string FromStr(const char* s) { return s ? std::string(s) : std::string(); }

dds_sequence_float FloatSeq(const std::vector<float>& v) {
  dds_sequence_float seq{};
  seq._maximum = seq._length = static_cast<uint32_t>(v.size());
  seq._buffer = v.empty() ? nullptr : const_cast<float*>(v.data());
  seq._release = false;
  return seq;
}
std::vector<float> FromFloatSeq(const dds_sequence_float& seq) {
  if (seq._length == 0 || seq._buffer == nullptr) return {};
  return std::vector<float>(seq._buffer, seq._buffer + seq._length);
}

template <typename Seq, typename T>
void PointSeq(Seq* seq, std::vector<T>& v) {
  seq->_maximum = seq->_length = static_cast<uint32_t>(v.size());
  seq->_buffer = v.empty() ? nullptr : v.data();
  seq->_release = false;
}

}  // namespace

Status CheckWireBounds(const embeddings::RankRequest& r) {
  auto too_long = [](const std::string& s) { return s.size() > RequestLimits::kMaxString; };
  auto error = [](const std::string& field, size_t n, size_t max) {
    return OutOfRangeError(field + ": " + std::to_string(n) + " exceeds the bound " + std::to_string(max));
  };
  for (const auto* s : {&r.task, &r.state, &r.object.id, &r.object.object_class, &r.object.material}) {
    if (too_long(*s)) return error("context string", s->size(), RequestLimits::kMaxString);
  }
  if (r.object.parts.size() > RequestLimits::kMaxParts) return error("object.parts", r.object.parts.size(), RequestLimits::kMaxParts);
  for (const auto& p : r.object.parts) {
    if (too_long(p.id) || too_long(p.affordance) || too_long(p.material)) {
      return error("object.parts string", std::max({p.id.size(), p.affordance.size(), p.material.size()}),
                   RequestLimits::kMaxString);
    }
  }
  if (r.object.descriptor.size() > RequestLimits::kMaxDescriptor) {
    return error("object.descriptor", r.object.descriptor.size(), RequestLimits::kMaxDescriptor);
  }
  if (r.grasps.size() > RequestLimits::kMaxGrasps) return error("grasps", r.grasps.size(), RequestLimits::kMaxGrasps);
  for (const auto& g : r.grasps) {
    if (too_long(g.id) || too_long(g.part_id)) return error("grasp id", std::max(g.id.size(), g.part_id.size()), RequestLimits::kMaxString);
    if (g.descriptor.size() > RequestLimits::kMaxDescriptor) return error("grasp descriptor", g.descriptor.size(), RequestLimits::kMaxDescriptor);
  }
  return Status::Ok();
}

void ToWire(const Status& status, const std::string& message, cage_idl_Status* out) {
  out->code = static_cast<int32_t>(status.code());
  out->message = Str(message);
}

Status FromWire(const cage_idl_Status& status) {
  if (status.code == 0) return Status::Ok();
  const int max_code = static_cast<int>(StatusCode::kInternal);
  const StatusCode code = status.code > 0 && status.code <= max_code ? static_cast<StatusCode>(status.code)
                                                                     : StatusCode::kInternal;
  return Status(code, FromStr(status.message));
}

RankBodyWire::RankBodyWire(const embeddings::RankRequest& r) {
  cage_idl_Context& ctx = body_.context;
  CopyBounded(r.task, ctx.task);
  CopyBounded(r.state, ctx.state);
  CopyBounded(r.object.id, ctx.object.id);
  CopyBounded(r.object.object_class, ctx.object.object_class);
  CopyBounded(r.object.material, ctx.object.material);
  parts_.resize(r.object.parts.size());
  for (size_t i = 0; i < parts_.size(); ++i) {
    CopyBounded(r.object.parts[i].id, parts_[i].id);
    CopyBounded(r.object.parts[i].affordance, parts_[i].affordance);
    CopyBounded(r.object.parts[i].material, parts_[i].material);
  }
  PointSeq(&ctx.object.parts, parts_);
  ctx.object.descriptor = FloatSeq(r.object.descriptor);
  grasps_.resize(r.grasps.size());
  for (size_t i = 0; i < grasps_.size(); ++i) {
    const embeddings::GraspCandidate& g = r.grasps[i];
    CopyBounded(g.id, grasps_[i].id);
    CopyBounded(g.part_id, grasps_[i].part_id);
    for (int k = 0; k < 3; ++k) grasps_[i].position[k] = g.position[k];
    for (int k = 0; k < 4; ++k) grasps_[i].orientation[k] = g.orientation[k];
    grasps_[i].descriptor = FloatSeq(g.descriptor);
  }
  PointSeq(&body_.grasps, grasps_);
  body_.top_k = r.top_k;
  body_.explain = r.explain;
  body_.reject_threshold = r.reject_threshold;
}

embeddings::RankRequest FromWire(const cage_idl_RankBody& body) {
  embeddings::RankRequest r;
  r.task = body.context.task;
  r.state = body.context.state;
  const cage_idl_ObjectSpec& o = body.context.object;
  r.object.id = o.id;
  r.object.object_class = o.object_class;
  r.object.material = o.material;
  for (uint32_t i = 0; i < o.parts._length; ++i) {
    r.object.parts.push_back({o.parts._buffer[i].id, o.parts._buffer[i].affordance, o.parts._buffer[i].material});
  }
  r.object.descriptor = FromFloatSeq(o.descriptor);
  r.grasps.resize(body.grasps._length);
  for (uint32_t i = 0; i < body.grasps._length; ++i) {
    const cage_idl_Grasp& g = body.grasps._buffer[i];
    embeddings::GraspCandidate& out = r.grasps[i];
    out.id = g.id;
    out.part_id = g.part_id;
    for (int k = 0; k < 3; ++k) out.position[k] = g.position[k];
    for (int k = 0; k < 4; ++k) out.orientation[k] = g.orientation[k];
    out.descriptor = FromFloatSeq(g.descriptor);
  }
  r.top_k = body.top_k;
  r.explain = body.explain;
  r.reject_threshold = body.reject_threshold;
  return r;
}

RankedGraspWire::RankedGraspWire(const embeddings::RankedGrasp& g) {
  CopyBounded(g.id, sample_.id);
  sample_.rank = g.rank;
  sample_.p_suitable = g.p_suitable;
  sample_.p_neutral = g.p_neutral;
  sample_.p_not_suitable = g.p_not_suitable;
  const size_t n = std::min(g.trace.steps.size(), RequestLimits::kMaxTraceSteps);
  steps_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const embeddings::TraceStep& s = g.trace.steps[i];
    CopyBounded(s.kind, steps_[i].kind);
    steps_[i].subject = Str(s.subject);
    steps_[i].predicate = Str(s.predicate);
    steps_[i].object = Str(s.object);
    steps_[i].weight = s.weight;
    steps_[i].text = Str(s.text);
  }
  PointSeq(&sample_.steps, steps_);
  sample_.summary = Str(g.trace.summary);
}

embeddings::RankedGrasp FromWire(const cage_idl_RankedGrasp& g) {
  embeddings::RankedGrasp out;
  out.id = g.id;
  out.rank = g.rank;
  out.p_suitable = g.p_suitable;
  out.p_neutral = g.p_neutral;
  out.p_not_suitable = g.p_not_suitable;
  out.trace.steps.resize(g.steps._length);
  for (uint32_t i = 0; i < g.steps._length; ++i) {
    const cage_idl_TraceStep& s = g.steps._buffer[i];
    out.trace.steps[i] = {s.kind, FromStr(s.subject), FromStr(s.predicate), FromStr(s.object), s.weight,
                          FromStr(s.text)};
  }
  out.trace.summary = FromStr(g.summary);
  return out;
}

RankReplyWire::RankReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                             const embeddings::RankReply* reply)
    : message_(status.message()) {
  sample_.client = client;
  sample_.request_id = request_id;
  ToWire(status, message_, &sample_.status);
  if (status.ok() && reply != nullptr) {
    sample_.rejected = reply->rejected;
    const size_t n = std::min(reply->grasps.size(), RequestLimits::kMaxGrasps);
    holders_.reserve(n);
    grasps_.reserve(n);
    for (size_t i = 0; i < n; ++i) {
      holders_.emplace_back(reply->grasps[i]);
      grasps_.push_back(holders_.back().sample());
    }
  }
  PointSeq(&sample_.grasps, grasps_);
}

embeddings::RankReply FromWire(const cage_idl_RankReply& reply) {
  embeddings::RankReply out;
  out.rejected = reply.rejected;
  out.grasps.reserve(reply.grasps._length);
  for (uint32_t i = 0; i < reply.grasps._length; ++i) out.grasps.push_back(FromWire(reply.grasps._buffer[i]));
  return out;
}

QueryReplyWire::QueryReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                               const kg::QueryResult* result)
    : message_(status.message()) {
  sample_.client = client;
  sample_.request_id = request_id;
  ToWire(status, message_, &sample_.status);
  if (status.ok() && result != nullptr) {
    sample_.truncated = result->truncated;
    variables_.resize(result->variables.size());
    for (size_t i = 0; i < variables_.size(); ++i) CopyBounded(result->variables[i], variables_[i].text);
    const size_t n = std::min(result->rows.size(), RequestLimits::kMaxQueryRows);
    if (n < result->rows.size()) sample_.truncated = true;
    rows_.resize(n);
    cells_.resize(n);
    lexical_.resize(n);
    for (size_t r = 0; r < n; ++r) {
      const auto& row = result->rows[r];
      cells_[r].resize(row.size());
      lexical_[r].resize(row.size());
      for (size_t c = 0; c < row.size(); ++c) {
        lexical_[r][c] = row[c].is_iri() ? row[c].text() : row[c].Lexical();
        cells_[r][c].lexical = Str(lexical_[r][c]);
        CopyBounded(row[c].DatatypeIri(), cells_[r][c].datatype);
      }
      PointSeq(&rows_[r].cells, cells_[r]);
    }
  }
  static_assert(sizeof(NameBuf) == sizeof(cage_idl_Name));
  sample_.variables._maximum = sample_.variables._length = static_cast<uint32_t>(variables_.size());
  sample_.variables._buffer = variables_.empty() ? nullptr : reinterpret_cast<cage_idl_Name*>(variables_.data());
  sample_.variables._release = false;
  PointSeq(&sample_.rows, rows_);
}

StatusOr<kg::QueryResult> FromWire(const cage_idl_GraphQueryReply& reply) {
  kg::QueryResult out;
  out.truncated = reply.truncated;
  for (uint32_t i = 0; i < reply.variables._length; ++i) out.variables.emplace_back(reply.variables._buffer[i]);
  out.rows.resize(reply.rows._length);
  for (uint32_t r = 0; r < reply.rows._length; ++r) {
    const cage_idl_Row& row = reply.rows._buffer[r];
    out.rows[r].reserve(row.cells._length);
    for (uint32_t c = 0; c < row.cells._length; ++c) {
      const cage_idl_Cell& cell = row.cells._buffer[c];
      if (cell.datatype[0] == '\0') {
        out.rows[r].push_back(kg::Term::Iri(FromStr(cell.lexical)));
      } else {
        CAGE_ASSIGN_OR_RETURN(kg::Term t, kg::Term::FromLiteral(FromStr(cell.lexical), cell.datatype));
        out.rows[r].push_back(std::move(t));
      }
    }
  }
  return out;
}

}  // namespace cage::api::internal
