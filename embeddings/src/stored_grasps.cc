// A stored object's grasps: its candidates as the store holds them (StoredGraspCandidates:
// part, descriptor, pose and frame), and the same object as an inline rank request
// (InlineRankRequest, used by the command line and the benchmarks).
#include "cage/embeddings/features.h"

#include <charconv>
#include <cmath>

#include "cage/kg/affordances.h"
#include "cage/kg/reasoning.h"

#include "features_internal.h"

namespace cage::embeddings {

kg::Term ObjectNodeOf(std::string_view id) { return vocab::NodeFromText(id); }

StatusOr<std::vector<GraspCandidate>> StoredGraspCandidates(const kg::TripleStore& store, std::string_view object_id,
                                                            std::vector<kg::TermId>* node_ids) {
  const kg::Term object = ObjectNodeOf(object_id);
  const auto object_term = store.Lookup(object);
  if (!object_term) return NotFoundError("object " + std::string(object_id) + " is not in the graph");
  const auto grasp_of = store.Lookup(vocab::Node(vocab::kGraspOf));
  struct Stored {
    int64_t index;
    kg::TermId node;
  };
  std::vector<Stored> nodes;
  if (grasp_of) {
    const auto index_p = store.Lookup(vocab::Node(vocab::kGraspIndex));
    store.Match(std::nullopt, *grasp_of, *object_term, [&](const kg::EncodedTriple& t) {
      int64_t index = std::numeric_limits<int64_t>::max();  // without an index: after the indexed ones
      if (index_p)
        store.Match(t.s, *index_p, std::nullopt, [&](const kg::EncodedTriple& i) {
          if (store.term(i.o).kind() == kg::TermKind::kInteger) index = store.term(i.o).integer();
          return false;
        });
      nodes.push_back({index, t.s});
      return true;
    });
  }
  if (nodes.empty()) {
    return NotFoundError("object " + std::string(object_id) +
                         " has no stored grasps (no ?g cage:graspOf it): give the grasp candidates in the request");
  }
  if (nodes.size() > RequestLimits::kMaxGrasps) {
    return OutOfRangeError("object " + std::string(object_id) + " has " + std::to_string(nodes.size()) +
                           " stored grasps, at most " + std::to_string(RequestLimits::kMaxGrasps) +
                           " can be ranked in one request: give the candidates in the request");
  }
  std::sort(nodes.begin(), nodes.end(), [&](const Stored& a, const Stored& b) {
    return a.index != b.index ? a.index < b.index : store.term(a.node).text() < store.term(b.node).text();
  });
  const auto pose_p = store.Lookup(vocab::Node(vocab::kPose)), frame_p = store.Lookup(vocab::Node(vocab::kPoseFrame));
  std::vector<GraspCandidate> out(nodes.size());
  if (node_ids) {
    node_ids->clear();
    for (const Stored& n : nodes) node_ids->push_back(n.node);
  }
  for (size_t i = 0; i < nodes.size(); ++i) {
    GraspCandidate& c = out[i];
    c.id = store.term(nodes[i].node).ToCompact();
    c.has_pose = false;
    if (pose_p)
      store.Match(nodes[i].node, *pose_p, std::nullopt, [&](const kg::EncodedTriple& t) {
        const std::vector<float>& v = store.term(t.o).vector();
        if (v.size() != 7) return false;
        double norm = 0;
        for (int k = 0; k < 4; ++k) norm += double(v[3 + k]) * v[3 + k];
        norm = std::sqrt(norm);
        if (!(norm > 0.5) || !std::isfinite(norm)) return false;  // not a rotation: no pose to execute
        // Stored as floats: each read as the decimal it was written as (0.06, not 0.0599999987),
        // the rotation renormalised in double.
        auto decimal = [](float x) {
          char buf[32];
          const auto end = std::to_chars(buf, buf + sizeof buf, x).ptr;
          double d = x;
          std::from_chars(buf, end, d);
          return d;
        };
        for (int k = 0; k < 3; ++k) c.position[k] = decimal(v[k]);
        double q[4], qn = 0;
        for (int k = 0; k < 4; ++k) {
          q[k] = decimal(v[3 + k]);
          qn += q[k] * q[k];
        }
        for (int k = 0; k < 4; ++k) c.orientation[k] = q[k] / std::sqrt(qn);
        c.has_pose = true;
        return false;
      });
    if (c.has_pose) {
      c.frame = "object";
      if (frame_p)
        store.Match(nodes[i].node, *frame_p, std::nullopt, [&](const kg::EncodedTriple& t) {
          if (store.term(t.o).kind() == kg::TermKind::kString) c.frame = store.term(t.o).text();
          return false;
        });
    }
  }
  return out;
}

StatusOr<RankRequest> InlineRankRequest(const kg::TripleStore& store, std::string_view object_id, bool inline_object) {
  RankRequest r;
  CAGE_ASSIGN_OR_RETURN(r.grasps, StoredGraspCandidates(store, object_id));
  const kg::Term object = ObjectNodeOf(object_id);
  for (GraspCandidate& c : r.grasps) {
    const kg::Term node = ObjectNodeOf(c.id);
    if (auto part = store.Object(node, vocab::Node(vocab::kOnPart))) c.part_id = part->ToCompact();
    if (auto d = store.Object(node, vocab::Node(vocab::kDescriptor)); d && d->kind() == kg::TermKind::kFloatVector)
      c.descriptor = d->vector();
    c.has_pose = true;  // an inline candidate has the pose it gives (the identity when none is stored)
  }
  if (!inline_object) {
    r.object.id = object.ToCompact();
    return r;
  }
  if (auto cls = store.Object(object, vocab::Node(vocab::kInstanceOf))) r.object.object_class = cls->ToCompact();
  if (r.object.object_class.empty()) return NotFoundError("object " + std::string(object_id) + " has no class (cage:instanceOf)");
  if (auto m = store.Object(object, vocab::Node(vocab::kMaterialP))) r.object.material = m->ToCompact();
  CAGE_ASSIGN_OR_RETURN(const std::vector<kg::PartFact> parts, kg::ObjectParts(store, object));
  for (const kg::PartFact& p : parts) {
    PartSpec spec{p.part.ToCompact(), p.affordance.ToCompact(), ""};
    // The part's own material only: an inherited one is the object's, which the request names.
    if (auto own = store.Object(p.part, vocab::Node(vocab::kMaterialP))) spec.material = own->ToCompact();
    r.object.parts.push_back(std::move(spec));
  }
  if (auto d = store.Object(object, vocab::Node(vocab::kDescriptor)); d && d->kind() == kg::TermKind::kFloatVector)
    r.object.descriptor = d->vector();
  return r;
}

}  // namespace cage::embeddings
