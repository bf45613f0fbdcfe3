// Test helpers for the CAGE service tests: loopback DDS options with a per-test domain id, a
// deterministic fake backend, and request builders.
//
// Domain ids 100-199 are reserved for tests/api (docs/service.md); every TEST uses its own so
// that ctest -j runs them in parallel without cross-talk.
#pragma once

#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>

#include "cage/api/config.h"
#include "cage/api/service.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/query.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "shell.h"

namespace cage::api::testing {

// Resident memory of process `pid` in kB (VmRSS of /proc/<pid>/status), or -1.
inline long RssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

inline DdsOptions Loopback(int domain) { return DdsOptions{.domain = domain, .config_xml = LoopbackConfigXml()}; }

// Ranks (the server validated the request) by a fixed function of the pose; knows the tasks
// pour/handover/scoop and the store objects "cage:known_mug" (parts handle, body). Sleeps
// `delay` per rank request.
class FakeBackend : public ServiceBackend {
 public:
  explicit FakeBackend(const kg::TripleStore* store = nullptr) : store_(store) {}
  std::chrono::milliseconds delay{0};

  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const override {
    if (delay.count() > 0) std::this_thread::sleep_for(delay);
    const embeddings::RankRequest& r = *request;  // validated by the server (service.h)
    const std::string task = Local(r.task);
    if (task != "pour" && task != "handover" && task != "scoop") {
      return NotFoundError("task '" + r.task + "' is not in the vocabulary");
    }
    if (!r.state.empty() && Local(r.state) != "hot" && Local(r.state) != "filled") {
      return NotFoundError("state '" + r.state + "' is not in the vocabulary");
    }
    for (const auto& p : r.object.parts) {
      if (p.affordance == "nonsense") return NotFoundError("affordance '" + p.affordance + "' is unknown");
      if (p.material == "unobtainium") return NotFoundError("material '" + p.material + "' is unknown");
    }
    if (!r.object.id.empty()) {
      if (Local(r.object.id) != "known_mug") return NotFoundError("object '" + r.object.id + "' is not in the store");
      for (const auto& g : r.grasps) {
        if (!g.part_id.empty() && g.part_id != "handle" && g.part_id != "body") {
          return NotFoundError("grasp '" + g.id + "': the object has no part '" + g.part_id + "'");
        }
      }
    }
    embeddings::RankReply reply;
    auto text = std::make_shared<embeddings::TraceText>();
    if (r.explain) {
      reply.context_steps.push_back({"fact", "<request>", "cage:task", text->Cat({"cage:", task}), 0.0, "asserted"});
      reply.text = text;
    }
    for (const auto& g : r.grasps) {
      embeddings::RankedGrasp out;
      out.id = g.id;
      out.p_suitable = 1.0 / (1.0 + std::exp(-(g.position[0] * 10 + (task == "pour" ? 0.5 : -0.5))));
      out.p_neutral = (1.0 - out.p_suitable) * 0.25;
      out.p_not_suitable = 1.0 - out.p_suitable - out.p_neutral;
      if (r.explain) {
        out.trace.summary = text->Cat({"grasp ", g.id, " for ", task});
        out.trace.steps.push_back({"fact", text->Cat({"cage:", g.id}), "cage:onPart", text->Add(g.part_id), 0.0,
                                   text->Cat({"lies on ", g.part_id})});
        out.trace.steps.push_back({"wide", "", "", "", out.p_suitable - 0.5, text->Cat({"task=", task, " × affordance"})});
        out.trace.text = text;
      }
      reply.grasps.push_back(std::move(out));
    }
    std::stable_sort(reply.grasps.begin(), reply.grasps.end(),
                     [](const auto& a, const auto& b) { return a.p_suitable > b.p_suitable; });
    for (size_t i = 0; i < reply.grasps.size(); ++i) reply.grasps[i].rank = static_cast<int>(i + 1);
    reply.rejected = reply.grasps.front().p_suitable < r.reject_threshold;
    if (r.top_k > 0 && reply.grasps.size() > static_cast<size_t>(r.top_k)) reply.grasps.resize(r.top_k);
    return reply;
  }

  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& r, std::string_view grasp_id) const override {
    embeddings::RankRequest all = *r;
    all.explain = true;
    all.top_k = 0;
    CAGE_ASSIGN_OR_RETURN(const embeddings::ValidRankRequest checked, embeddings::ValidRankRequest::Check(std::move(all)));
    CAGE_ASSIGN_OR_RETURN(embeddings::RankReply reply, Rank(checked));
    for (const auto& g : reply.grasps) {
      if (g.id == grasp_id) return embeddings::ExplainReply{g, reply.model_version};
    }
    return NotFoundError("no grasp candidate '" + std::string(grasp_id) + "'");
  }

  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  const kg::QueryBudget& budget) const override {
    if (store_ == nullptr) return FailedPreconditionError("no store");
    return kg::RunQuery(*store_, pattern, limit, budget);
  }

 private:
  static std::string Local(const std::string& s) { return std::string(kg::vocab::LocalName(s)); }
  const kg::TripleStore* store_;
};

// `n` objects of one class. The probe's pattern below has n^3 solutions on it: unbounded,
// a query for it would run for hours.
inline std::unique_ptr<kg::TripleStore> CrowdedStore(int n) {
  auto store = kg::TripleStore::InMemory();
  kg::Batch b;
  for (int i = 0; i < n; ++i) {
    b.Add(kg::Term::Iri("https://w3id.org/cage/ns#mug_" + std::to_string(i)),
          kg::Term::Iri("https://w3id.org/cage/ns#instanceOf"), kg::Term::Iri("https://w3id.org/cage/ns#mug"));
  }
  if (!store->Apply(b).ok()) return nullptr;
  return store;
}
inline constexpr const char* kExplosiveQuery = "?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c";

// An inline mug with a handle and a body and `n` grasp candidates g0..g{n-1} (prefix `prefix`).
inline embeddings::RankRequest MugRequest(size_t n, bool explain = false, const std::string& prefix = "g") {
  embeddings::RankRequest r;
  r.task = "pour";
  r.state = "hot";
  r.object.object_class = "mug";
  r.object.material = "ceramic";
  r.object.parts = {{"handle", "handle", "ceramic"}, {"body", "contain", ""}};
  for (size_t i = 0; i < n; ++i) {
    embeddings::GraspCandidate g;
    g.id = prefix + std::to_string(i);
    g.position = {0.01 * static_cast<double>(i % 17) - 0.08, 0.02, 0.05};
    g.part_id = i % 2 ? "handle" : "body";
    g.descriptor = {0.1f, 0.2f, static_cast<float>(i)};
    r.grasps.push_back(std::move(g));
  }
  r.explain = explain;
  return r;
}

}  // namespace cage::api::testing
