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
static_assert(cage_idl_MAX_QUERY_ROWS == kg::QueryLimits::kMaxRows);
static_assert(cage_idl_MAX_QUERY_TEXT == kg::QueryLimits::kMaxText);
// A request's lists may exceed the limits on the wire (then the server answers out_of_range).
static_assert(cage_idl_WIRE_MAX_GRASPS == 2 * RequestLimits::kMaxGrasps);
static_assert(cage_idl_WIRE_MAX_PARTS == 2 * RequestLimits::kMaxParts);
static_assert(cage_idl_WIRE_MAX_DESCRIPTOR == 2 * RequestLimits::kMaxDescriptor);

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
  // What the wire cannot carry as it is: a NUL (it would end its string, so the request would
  // mean something else there than offline), a string over its char array's bound (it would be
  // cut), a list over its IDL sequence bound. Each of these is also an error of
  // ValidateRankRequest, which then names it in its one wording.
  static_assert(cage_idl_WIRE_MAX_PARTS >= RequestLimits::kMaxParts && cage_idl_WIRE_MAX_GRASPS >= RequestLimits::kMaxGrasps &&
                cage_idl_WIRE_MAX_DESCRIPTOR >= RequestLimits::kMaxDescriptor);
  auto bad = [](const std::string& s) { return s.size() > RequestLimits::kMaxString || s.find('\0') != std::string::npos; };
  bool cannot = bad(r.task) || bad(r.state) || bad(r.object.id) || bad(r.object.object_class) || bad(r.object.material) ||
                r.object.parts.size() > cage_idl_WIRE_MAX_PARTS || r.object.descriptor.size() > cage_idl_WIRE_MAX_DESCRIPTOR ||
                r.grasps.size() > cage_idl_WIRE_MAX_GRASPS;
  for (const auto& p : r.object.parts) cannot = cannot || bad(p.id) || bad(p.affordance) || bad(p.material);
  for (const auto& g : r.grasps)
    cannot = cannot || bad(g.id) || bad(g.part_id) || bad(g.frame) || g.descriptor.size() > cage_idl_WIRE_MAX_DESCRIPTOR;
  if (!cannot) return Status::Ok();
  Status s = embeddings::ValidateRankRequest(r);
  return s.ok() ? InternalError("CheckWireBounds: a request the wire cannot carry passed ValidateRankRequest") : s;
}

StatusOr<embeddings::ValidRankRequest> TakeRankRequest(const cage_idl_RankBody& body) {
  return embeddings::ValidRankRequest::Check(FromWire(body));
}

StatusOr<embeddings::ValidRankRequest> TakeExplainRequest(const cage_idl_RankBody& body, std::string_view grasp_id,
                                                          std::string_view versus_id) {
  CAGE_ASSIGN_OR_RETURN(embeddings::ValidRankRequest valid, TakeRankRequest(body));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(grasp_id, "grasp_id", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(versus_id, "versus_id", false));
  return valid;
}

namespace {
size_t StrBytes(const char* s) { return 4 + (s ? std::strlen(s) + 1 : 1); }
size_t GraspBytes(const cage_idl_RankedGrasp& g) {
  return StrBytes(g.id) + 4 + 3 * 8 + 1 + 7 * 8 + 2 * 4 + 4 + 48 * size_t{g.steps._length} + 2 * 4;
}
}  // namespace

size_t ApproxBytes(const cage_idl_RankReply& r) {
  size_t n = 64 + StrBytes(r.status.message) + 48 * size_t{r.context_steps._length} + r.text._length;
  for (uint32_t i = 0; i < r.grasps._length; ++i) n += GraspBytes(r.grasps._buffer[i]);
  return n;
}

size_t ApproxBytes(const cage_idl_ExplainReply& r) {
  return 64 + StrBytes(r.status.message) + GraspBytes(r.grasp) + r.text._length;
}

size_t ApproxBytes(const cage_idl_GraphQueryReply& r) {
  size_t n = 64 + StrBytes(r.status.message) + 8 * size_t{r.variables._length};
  for (uint32_t i = 0; i < r.variables._length; ++i) n += std::strlen(r.variables._buffer[i]);
  for (uint32_t i = 0; i < r.rows._length; ++i) {
    const cage_idl_Row& row = r.rows._buffer[i];
    n += 4;
    for (uint32_t c = 0; c < row.cells._length; ++c) n += StrBytes(row.cells._buffer[c].lexical) + StrBytes(row.cells._buffer[c].datatype);
  }
  return n;
}

void ToWire(const Status& status, const std::string& message, cage_idl_Status* out) {
  out->code = static_cast<int32_t>(status.code());
  out->message = Str(message);
}

Status FromWire(const cage_idl_Status& status) {
  if (status.code == 0) return Status::Ok();
  const int max_code = static_cast<int>(kLastStatusCode);
  const StatusCode code = status.code > 0 && status.code <= max_code ? static_cast<StatusCode>(status.code)
                                                                     : StatusCode::kInternal;
  std::string message = FromStr(status.message);
  // Found by fuzz_wire: a foreign server's error reply without a message must still say what it is.
  if (message.empty()) message = "the server's error reply carries no message (code " + std::to_string(status.code) + ")";
  return Status(code, std::move(message));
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
    CopyBounded(g.frame, grasps_[i].frame);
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
    out.frame = g.frame;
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

static_assert(cage_idl_STEP_SPANS == 10);

TextPool::TextPool(const embeddings::TraceText* main) : main_(main), main_size_(main ? main->size() : 0) {}

void TextPool::Add(std::string_view s, uint32_t* span) {
  span[1] = static_cast<uint32_t>(s.size());
  if (s.empty()) {
    span[0] = 0;
    return;
  }
  const size_t at = main_ ? main_->OffsetOf(s) : embeddings::TraceText::npos;
  if (at != embeddings::TraceText::npos && at + s.size() <= main_size_) {
    span[0] = static_cast<uint32_t>(at);
    return;
  }
  span[0] = static_cast<uint32_t>(main_size_ + extra_.size());
  extra_ += s;
}

void TextPool::AddSteps(const std::vector<embeddings::TraceStep>& steps, std::vector<cage_idl_TraceStep>* out) {
  const size_t n = std::min(steps.size(), RequestLimits::kMaxTraceSteps);
  for (size_t i = 0; i < n; ++i) {
    const embeddings::TraceStep& s = steps[i];
    cage_idl_TraceStep& w = out->emplace_back();
    Add(s.kind, &w.spans[0]);
    Add(s.subject, &w.spans[2]);
    Add(s.predicate, &w.spans[4]);
    Add(s.object, &w.spans[6]);
    Add(s.text, &w.spans[8]);
    w.weight = s.weight;
  }
}

dds_sequence_octet TextPool::sequence() {
  std::string_view pool = extra_;
  if (main_size_ > 0 && main_->blocks() == 1 && extra_.empty()) {
    pool = main_->block(0);  // the reply's own text, as it is
  } else if (main_size_ > 0) {
    joined_.clear();
    joined_.reserve(main_size_ + extra_.size());
    for (size_t b = 0; b < main_->blocks(); ++b) joined_ += main_->block(b);
    joined_ += extra_;
    pool = joined_;
  }
  dds_sequence_octet seq{};
  seq._maximum = seq._length = static_cast<uint32_t>(pool.size());
  seq._buffer = pool.empty() ? nullptr : reinterpret_cast<uint8_t*>(const_cast<char*>(pool.data()));
  seq._release = false;
  return seq;
}

TextReader::TextReader(const dds_sequence_octet& pool) : length_(pool._length) {
  if (pool._length == 0) return;
  if (pool._buffer == nullptr) {
    missing_ = true;
    return;
  }
  auto text = std::make_shared<embeddings::TraceText>(pool._length);
  pool_ = text->Add(std::string_view(reinterpret_cast<const char*>(pool._buffer), pool._length));
  text_ = std::move(text);
}

Status TextReader::View(const uint32_t* span, std::string_view* out) const {
  const uint64_t end = uint64_t{span[0]} + span[1];
  if (end > length_ || (span[1] > 0 && missing_)) {
    return DataLossError("malformed reply: a trace string lies outside the reply's text (" + std::to_string(span[0]) +
                         "+" + std::to_string(span[1]) + " > " + std::to_string(length_) + ")");
  }
  *out = span[1] == 0 ? std::string_view() : pool_.substr(span[0], span[1]);
  return Status::Ok();
}

Status TextReader::Get(const uint32_t* span, std::string* out) const {
  std::string_view text;
  CAGE_RETURN_IF_ERROR(View(span, &text));
  out->assign(text);
  return Status::Ok();
}

Status TextReader::Steps(const dds_sequence_cage_idl_TraceStep& steps, std::vector<embeddings::TraceStep>* out) const {
  out->clear();
  out->reserve(steps._length);
  for (uint32_t i = 0; i < steps._length; ++i) {
    const cage_idl_TraceStep& s = steps._buffer[i];
    embeddings::TraceStep& step = out->emplace_back();
    CAGE_RETURN_IF_ERROR(View(&s.spans[0], &step.kind));
    CAGE_RETURN_IF_ERROR(View(&s.spans[2], &step.subject));
    CAGE_RETURN_IF_ERROR(View(&s.spans[4], &step.predicate));
    CAGE_RETURN_IF_ERROR(View(&s.spans[6], &step.object));
    CAGE_RETURN_IF_ERROR(View(&s.spans[8], &step.text));
    step.weight = s.weight;
  }
  return Status::Ok();
}

namespace {

// The fixed fields of a ranked grasp; its steps and summary are set by the caller.
cage_idl_RankedGrasp GraspHead(const embeddings::RankedGrasp& g) {
  cage_idl_RankedGrasp out{};
  CopyBounded(g.id, out.id);
  out.rank = g.rank;
  out.p_suitable = g.p_suitable;
  out.p_neutral = g.p_neutral;
  out.p_not_suitable = g.p_not_suitable;
  out.has_pose = g.has_pose;
  for (int k = 0; k < 3; ++k) out.position[k] = g.position[k];
  for (int k = 0; k < 4; ++k) out.orientation[k] = g.orientation[k];
  return out;
}

Status GraspFromWire(const cage_idl_RankedGrasp& g, const TextReader& text, embeddings::RankedGrasp* out) {
  out->id = g.id;
  out->rank = g.rank;
  out->p_suitable = g.p_suitable;
  out->p_neutral = g.p_neutral;
  out->p_not_suitable = g.p_not_suitable;
  out->has_pose = g.has_pose;
  for (int k = 0; k < 3; ++k) out->position[k] = g.position[k];
  for (int k = 0; k < 4; ++k) out->orientation[k] = g.orientation[k];
  CAGE_RETURN_IF_ERROR(text.Get(g.frame, &out->frame));
  CAGE_RETURN_IF_ERROR(text.Get(g.part, &out->part));
  CAGE_RETURN_IF_ERROR(text.Steps(g.steps, &out->trace.steps));
  CAGE_RETURN_IF_ERROR(text.View(g.summary, &out->trace.summary));
  if (!out->trace.steps.empty() || !out->trace.summary.empty()) out->trace.text = text.text();
  return Status::Ok();
}

// The text most of a reply's trace views lie in: the reply's own, else the first trace's.
std::shared_ptr<const embeddings::TraceText> MainText(const Status& status, const embeddings::RankReply* reply) {
  if (!status.ok() || reply == nullptr) return nullptr;
  if (reply->text) return reply->text;
  for (const auto& g : reply->grasps)
    if (g.trace.text) return g.trace.text;
  return nullptr;
}

// The fields every reply sample starts with: who asked, which request, its status (whose
// message the holder keeps alive in `message`).
template <typename Sample>
void SetReplyHead(uint64_t client, uint64_t request_id, const Status& status, const std::string& message,
                  Sample* sample) {
  sample->slot = ReplySlot(client);
  sample->client = client;
  sample->request_id = request_id;
  ToWire(status, message, &sample->status);
}

}  // namespace

RankReplyWire::RankReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                             const embeddings::RankReply* reply)
    : message_(status.message()), text_(MainText(status, reply)), pool_(text_.get()) {
  SetReplyHead(client, request_id, status, message_, &sample_);
  if (status.ok() && reply != nullptr) {
    sample_.rejected = reply->rejected;
    CopyBounded(reply->model_version, sample_.model_version);
    const size_t n = std::min(reply->grasps.size(), RequestLimits::kMaxGrasps);
    // Sized up front: the grasps point into steps_, which must not move.
    size_t steps = 0;
    for (size_t i = 0; i < n; ++i) steps += std::min(reply->grasps[i].trace.steps.size(), RequestLimits::kMaxTraceSteps);
    steps_.reserve(steps);
    grasps_.reserve(n);
    pool_.AddSteps(reply->context_steps, &context_steps_);
    for (size_t i = 0; i < n; ++i) {
      const embeddings::RankedGrasp& g = reply->grasps[i];
      cage_idl_RankedGrasp out = GraspHead(g);
      pool_.Add(g.frame, out.frame);
      pool_.Add(g.part, out.part);
      const size_t first = steps_.size();
      pool_.AddSteps(g.trace.steps, &steps_);
      out.steps._maximum = out.steps._length = static_cast<uint32_t>(steps_.size() - first);
      out.steps._buffer = out.steps._length == 0 ? nullptr : steps_.data() + first;
      out.steps._release = false;
      pool_.Add(g.trace.summary, out.summary);
      grasps_.push_back(out);
    }
  }
  PointSeq(&sample_.context_steps, context_steps_);
  PointSeq(&sample_.grasps, grasps_);
  sample_.text = pool_.sequence();
}

StatusOr<embeddings::RankReply> FromWire(const cage_idl_RankReply& reply) {
  const TextReader text(reply.text);
  embeddings::RankReply out;
  out.rejected = reply.rejected;
  out.model_version = reply.model_version;
  CAGE_RETURN_IF_ERROR(text.Steps(reply.context_steps, &out.context_steps));
  if (!out.context_steps.empty()) out.text = text.text();
  out.grasps.resize(reply.grasps._length);
  for (uint32_t i = 0; i < reply.grasps._length; ++i) {
    CAGE_RETURN_IF_ERROR(GraspFromWire(reply.grasps._buffer[i], text, &out.grasps[i]));
  }
  return out;
}

ExplainReplyWire::ExplainReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                                   const embeddings::ExplainReply* reply)
    : message_(status.message()),
      text_(status.ok() && reply != nullptr ? reply->grasp.trace.text : nullptr),
      pool_(text_.get()) {
  SetReplyHead(client, request_id, status, message_, &sample_);
  if (status.ok() && reply != nullptr) {
    CopyBounded(reply->model_version, sample_.model_version);
    const embeddings::RankedGrasp* grasp = &reply->grasp;
    sample_.grasp = GraspHead(*grasp);
    pool_.Add(grasp->frame, sample_.grasp.frame);
    pool_.Add(grasp->part, sample_.grasp.part);
    pool_.AddSteps(grasp->trace.steps, &steps_);
    pool_.Add(grasp->trace.summary, sample_.grasp.summary);
  }
  PointSeq(&sample_.grasp.steps, steps_);
  sample_.text = pool_.sequence();
}

StatusOr<embeddings::ExplainReply> FromWire(const cage_idl_ExplainReply& reply) {
  embeddings::ExplainReply out;
  CAGE_RETURN_IF_ERROR(GraspFromWire(reply.grasp, TextReader(reply.text), &out.grasp));
  out.model_version = reply.model_version;
  return out;
}

QueryReplyWire::QueryReplyWire(uint64_t client, uint64_t request_id, const Status& status,
                               const kg::QueryResult* result)
    : message_(status.message()) {
  SetReplyHead(client, request_id, status, message_, &sample_);
  if (status.ok() && result != nullptr) {
    sample_.truncated = result->truncated;
    variables_.resize(result->variables.size());
    for (size_t i = 0; i < variables_.size(); ++i) CopyBounded(result->variables[i], variables_[i].text);
    const size_t n = std::min(result->rows.size(), kg::QueryLimits::kMaxRows);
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
    // One cell per variable: a foreign writer's shorter row would be read past its end by
    // every consumer of the result (ToTable, ToJson index rows by variable).
    if (row.cells._length != reply.variables._length) {
      return DataLossError("malformed graph query reply: row " + std::to_string(r + 1) + " has " +
                           std::to_string(row.cells._length) + " cells for " + std::to_string(reply.variables._length) +
                           " variables");
    }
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
