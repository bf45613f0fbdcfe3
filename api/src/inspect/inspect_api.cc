// The inspector's JSON (inspect_api.h), read straight from the store's indexes; the object page's
// parts come from kg::ObjectParts (the rule the scorer uses, class defaults included), the
// ranking from embeddings::Ranker with a stored model version.
#include "inspect_api.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <deque>
#include <nlohmann/json.hpp>
#include <set>

#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"
#include "cli/node_text.h"
#include "cli/service_common.h"

namespace cage::inspect {
namespace {

using Json = nlohmann::ordered_json;
using kg::Term;
using kg::TripleStore;
using kg::vocab::Node;

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

Json Provenance(const kg::Provenance& p) { return {{"origin", kg::OriginName(p.origin)}, {"source", p.source}}; }

// A term for a page: IRIs by their compact id (a link), literals by their compact text.
Json TermJson(const Term& t) {
  if (t.is_iri()) return {{"id", t.ToCompact()}, {"iri", t.text()}};
  return {{"literal", t.ToCompact()}, {"datatype", t.DatatypeIri()}};
}

// The provenance of the stored triple (s, p, o) (asserted, "" when absent, which no caller asks).
kg::Provenance ProvenanceOf(const TripleStore& store, const Term& s, const Term& p, const Term& o) {
  auto si = store.Lookup(s), pi = store.Lookup(p), oi = store.Lookup(o);
  kg::Provenance out;
  if (!si || !pi || !oi) return out;
  store.Match(si, pi, oi, [&](const kg::EncodedTriple& t) {
    out = store.provenance(t);
    return false;
  });
  return out;
}

// {"value": term, "provenance": ...} for the first (s, p, ?) fact, null when none.
Json FactJson(const TripleStore& store, const Term& s, std::string_view predicate) {
  const Term p = Node(predicate);
  auto o = store.Object(s, p);
  if (!o) return nullptr;
  return {{"value", TermJson(*o)}, {"provenance", Provenance(ProvenanceOf(store, s, p, *o))}};
}

std::string Label(const TripleStore& store, const Term& t) {
  if (auto name = store.Object(t, Node(kg::vocab::kName)); name && name->kind() == kg::TermKind::kString) return name->text();
  return t.LocalName();
}

Json Classes(const TripleStore& store, const Term& t) {
  Json out = Json::array();
  for (const auto& c : store.ClassesOf(t)) out.push_back(Term::Iri(c).ToCompact());
  return out;
}

bool IsA(const TripleStore& store, const Term& t, std::string_view cls) {
  auto classes = store.ClassesOf(t);
  return std::find(classes.begin(), classes.end(), kg::vocab::Iri(cls)) != classes.end();
}

Json Statements(const std::vector<kg::Statement>& statements, size_t limit) {
  Json out = Json::array();
  for (size_t i = 0; i < statements.size() && i < limit; ++i) {
    const kg::Statement& st = statements[i];
    out.push_back({{"subject", TermJson(st.subject)},
                   {"predicate", TermJson(st.predicate)},
                   {"object", TermJson(st.object)},
                   {"provenance", Provenance(st.provenance)}});
  }
  return out;
}

Json ObjectPage(const TripleStore& store, const Term& obj) {
  Json page;
  page["class"] = FactJson(store, obj, kg::vocab::kInstanceOf);
  page["material"] = FactJson(store, obj, kg::vocab::kMaterialP);
  Json parts = Json::array();
  if (auto facts = kg::ObjectParts(store, obj); facts.ok()) {
    for (const kg::PartFact& f : *facts) {
      Json part = {{"part", TermJson(f.part)},
                   {"affordance", TermJson(f.affordance)},
                   {"material", f.material ? TermJson(*f.material) : Json(nullptr)},
                   {"provenance", Provenance(f.provenance)}};
      Json evidence = Json::array();
      for (const kg::Statement& st : f.evidence)
        evidence.push_back({{"fact", st.subject.ToCompact() + " " + st.predicate.ToCompact() + " " + st.object.ToCompact()},
                            {"provenance", Provenance(st.provenance)}});
      part["evidence"] = std::move(evidence);
      parts.push_back(std::move(part));
    }
  }
  page["parts"] = std::move(parts);
  Json grasps = Json::array();
  std::vector<Term> grasp_nodes = store.Subjects(Node(kg::vocab::kGraspOf), obj);
  for (const Term& g : grasp_nodes) {
    grasps.push_back({{"grasp", TermJson(g)},
                      {"provenance", Provenance(ProvenanceOf(store, g, Node(kg::vocab::kGraspOf), obj))},
                      {"index", FactJson(store, g, kg::vocab::kGraspIndex)},
                      {"part", FactJson(store, g, kg::vocab::kOnPart)},
                      {"approach", FactJson(store, g, kg::vocab::kApproachP)},
                      {"height", FactJson(store, g, kg::vocab::kHeightRegionP)},
                      {"protrusion", FactJson(store, g, kg::vocab::kProtrusionP)}});
  }
  page["grasps"] = std::move(grasps);
  Json contexts = Json::array();
  const Term context_p = Node(kg::vocab::kContextP), label_p = Node(kg::vocab::kLabelValue);
  for (const Term& c : store.Subjects(Node(kg::vocab::kObjectP), obj)) {
    std::map<int64_t, size_t> labels;
    for (const Term& l : store.Subjects(context_p, c))
      if (auto v = store.Object(l, label_p); v && v->kind() == kg::TermKind::kInteger) ++labels[v->integer()];
    contexts.push_back({{"context", TermJson(c)},
                        {"task", FactJson(store, c, kg::vocab::kTaskP)},
                        {"state", FactJson(store, c, kg::vocab::kStateP)},
                        {"labels", {{"suitable", labels[1]}, {"neutral", labels[0]}, {"not_suitable", labels[-1]}}}});
  }
  page["contexts"] = std::move(contexts);
  page["shape"] = {{"upright", FactJson(store, obj, kg::vocab::kUprightShapeP)},
                   {"footprint", FactJson(store, obj, kg::vocab::kFootprintP)},
                   {"containment", FactJson(store, obj, kg::vocab::kContainmentP)},
                   {"size", FactJson(store, obj, kg::vocab::kSizeClassP)}};
  return page;
}

}  // namespace

StatusOr<std::string> SearchJson(const TripleStore& store, std::string_view q, size_t limit) {
  if (q.empty()) return InvalidArgumentError("q: give part of a node's name to search for");
  if (q.size() > 200) return InvalidArgumentError("q: at most 200 bytes");
  const std::string needle = Lower(q);
  const Term name_p = Node(kg::vocab::kName), description_p = Node(kg::vocab::kDescription);
  Json results = Json::array();
  bool truncated = false;
  for (kg::TermId id = 0; id < store.term_count(); ++id) {
    const Term& t = store.term(id);
    if (!t.is_iri() || store.Count(id, std::nullopt, std::nullopt) == 0) continue;  // subjects only: nodes with facts
    bool hit = Lower(t.LocalName()).find(needle) != std::string::npos;
    for (const Term* p : {&name_p, &description_p}) {
      if (hit) break;
      if (auto v = store.Object(t, *p); v && v->kind() == kg::TermKind::kString) hit = Lower(v->text()).find(needle) != std::string::npos;
    }
    if (!hit) continue;
    if (results.size() >= limit) {
      truncated = true;
      break;
    }
    results.push_back({{"id", t.ToCompact()}, {"iri", t.text()}, {"label", Label(store, t)}, {"classes", Classes(store, t)}});
  }
  return Json{{"query", std::string(q)}, {"results", std::move(results)}, {"truncated", truncated}}.dump();
}

StatusOr<std::string> NodeJson(const TripleStore& store, const std::string& text) {
  CAGE_ASSIGN_OR_RETURN(Term node, cli::ResolveNode(store, text));
  constexpr size_t kLimit = 500;
  const auto about = store.StatementsAbout(node);
  const auto mentioning = store.StatementsMentioning(node);
  Json page = {{"id", node.ToCompact()}, {"iri", node.text()}, {"label", Label(store, node)},
               {"classes", Classes(store, node)},
               {"facts", Statements(about, kLimit)}, {"facts_total", about.size()},
               {"mentions", Statements(mentioning, kLimit)}, {"mentions_total", mentioning.size()}};
  if (IsA(store, node, kg::vocab::kObject)) page["object"] = ObjectPage(store, node);
  if (IsA(store, node, kg::vocab::kContext)) page["context"] = true;
  return page.dump();
}

StatusOr<std::string> GraphJson(const TripleStore& store, const std::string& text, int depth, size_t max_nodes) {
  if (depth < 0 || depth > 3) return InvalidArgumentError("depth: 0 to 3");
  if (max_nodes == 0 || max_nodes > 1000) return InvalidArgumentError("max: 1 to 1000 nodes");
  CAGE_ASSIGN_OR_RETURN(Term root, cli::ResolveNode(store, text));
  std::map<std::string, Term> nodes;  // id -> term, in the order found
  std::vector<std::string> order;
  std::deque<std::pair<Term, int>> todo{{root, 0}};
  nodes.emplace(root.ToCompact(), root);
  order.push_back(root.ToCompact());
  Json edges = Json::array();
  std::set<std::string> seen_edges;
  bool truncated = false;
  while (!todo.empty()) {
    auto [n, d] = todo.front();
    todo.pop_front();
    auto add_edge = [&](const kg::Statement& st) {
      if (!st.object.is_iri() || st.predicate == kg::vocab::Type()) return;
      const Term& other = st.subject == n ? st.object : st.subject;
      const std::string oid = other.ToCompact();
      if (!nodes.count(oid)) {
        if (d >= depth) return;
        if (nodes.size() >= max_nodes) {
          truncated = true;
          return;
        }
        nodes.emplace(oid, other);
        order.push_back(oid);
        todo.push_back({other, d + 1});
      }
      const std::string key = st.subject.ToCompact() + " " + st.predicate.ToCompact() + " " + st.object.ToCompact();
      if (!seen_edges.insert(key).second) return;
      edges.push_back({{"source", st.subject.ToCompact()}, {"target", st.object.ToCompact()},
                       {"label", st.predicate.LocalName()}, {"inferred", st.provenance.origin == kg::Origin::kInferred}});
    };
    for (const auto& st : store.StatementsAbout(n)) add_edge(st);
    for (const auto& st : store.StatementsMentioning(n)) add_edge(st);
  }
  Json out_nodes = Json::array();
  for (const std::string& id : order) {
    const Term& t = nodes.at(id);
    auto classes = store.ClassesOf(t);
    out_nodes.push_back({{"id", id}, {"label", Label(store, t)},
                         {"class", classes.empty() ? std::string() : Term::Iri(classes.front()).LocalName()}});
  }
  return Json{{"root", root.ToCompact()}, {"nodes", std::move(out_nodes)}, {"edges", std::move(edges)}, {"truncated", truncated}}
      .dump();
}

StatusOr<std::string> ModelsJson(const TripleStore& store) {
  CAGE_ASSIGN_OR_RETURN(auto models, store.ListModels());
  Json out = Json::array();
  for (const kg::StoredModel& m : models) {
    const auto created = std::chrono::system_clock::time_point(std::chrono::milliseconds(m.created_unix_ms));
    out.push_back({{"id", m.id},
                   {"created", embeddings::UtcTimestamp(created)},
                   {"description", m.description},
                   {"size_bytes", m.size_bytes},
                   {"active", m.active},
                   {"activated_by", m.activated_by}});
  }
  return Json{{"models", std::move(out)}}.dump();
}

StatusOr<const embeddings::Ranker*> ContextRanking::RankerFor(const std::string& model, std::string* version) {
  CAGE_ASSIGN_OR_RETURN(auto models, store_.ListModels());
  const kg::StoredModel* chosen = nullptr;
  for (const kg::StoredModel& m : models)
    if (model.empty() ? m.active : m.id == model) chosen = &m;
  if (!chosen) {
    if (model.empty())
      return FailedPreconditionError("the store has no active model version (store one: cage graph models --store STORE --put model.cage)");
    return NotFoundError("no model version " + model + " in the store (see /api/models)");
  }
  std::lock_guard<std::mutex> lock(mu_);
  auto it = rankers_.find(chosen->id);
  if (it == rankers_.end()) {
    CAGE_ASSIGN_OR_RETURN(auto ranker, cli::RankerForStoredModel(store_, *chosen));
    it = rankers_.emplace(chosen->id, std::move(ranker)).first;
  }
  *version = it->second->version();
  return it->second.get();
}

StatusOr<std::string> ContextRanking::Json(const std::string& text, const std::string& model) {
  CAGE_ASSIGN_OR_RETURN(Term ctx, cli::ResolveNode(store_, text));
  if (!IsA(store_, ctx, kg::vocab::kContext)) return InvalidArgumentError(ctx.ToCompact() + " is not a cage:Context");
  auto task = store_.Object(ctx, Node(kg::vocab::kTaskP));
  auto state = store_.Object(ctx, Node(kg::vocab::kStateP));
  auto object = store_.Object(ctx, Node(kg::vocab::kObjectP));
  if (!task || !object) return FailedPreconditionError(ctx.ToCompact() + " has no task or no object");
  nlohmann::ordered_json page = {{"id", ctx.ToCompact()},
                                 {"task", FactJson(store_, ctx, kg::vocab::kTaskP)},
                                 {"state", FactJson(store_, ctx, kg::vocab::kStateP)},
                                 {"object", FactJson(store_, ctx, kg::vocab::kObjectP)}};
  nlohmann::ordered_json labels = nlohmann::ordered_json::object();
  for (const Term& l : store_.Subjects(Node(kg::vocab::kContextP), ctx)) {
    auto g = store_.Object(l, Node(kg::vocab::kGraspP));
    auto v = store_.Object(l, Node(kg::vocab::kLabelValue));
    if (g && v && v->kind() == kg::TermKind::kInteger)
      labels[g->ToCompact()] = {{"value", v->integer()}, {"label", l.ToCompact()},
                                {"provenance", Provenance(ProvenanceOf(store_, l, Node(kg::vocab::kLabelValue), *v))}};
  }
  page["labels"] = std::move(labels);
  std::string version;
  auto ranker = RankerFor(model, &version);
  if (!ranker.ok()) {
    page["ranking_error"] = ranker.status().ToString();
    return page.dump();
  }
  embeddings::RankRequest request;
  request.task = task->LocalName();
  if (state) request.state = state->LocalName();
  request.object.id = object->ToCompact();
  request.explain = true;
  auto reply = (*ranker)->Rank(request);
  if (!reply.ok()) {
    page["ranking_error"] = reply.status().ToString();
    return page.dump();
  }
  page["model"] = version;
  page["ranking"] = nlohmann::ordered_json::parse(embeddings::RankReplyToJson(*reply));
  return page.dump();
}

}  // namespace cage::inspect
