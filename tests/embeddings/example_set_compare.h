// Test-only: two ExampleSets compared row for row — what every row says, its object and grasp
// features, its facts as statements — and their context groups (IncrementalExamples' guarantee).
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "cage/embeddings/features.h"

namespace cage::embeddings::testing {

inline void ExpectSameObject(const ObjectFeatures& a, const ObjectFeatures& b, const std::string& where) {
  EXPECT_EQ(a.object, b.object) << where;
  EXPECT_EQ(a.object_class, b.object_class) << where;
  EXPECT_EQ(a.material, b.material) << where;
  EXPECT_EQ(a.dense, b.dense) << where;
  EXPECT_EQ(a.upright + a.footprint + a.containment + a.size, b.upright + b.footprint + b.containment + b.size) << where;
  ASSERT_EQ(a.parts.size(), b.parts.size()) << where;
  for (size_t i = 0; i < a.parts.size(); ++i) {
    const PartFeature &p = a.parts[i], &q = b.parts[i];
    EXPECT_TRUE(p.part == q.part && p.affordance == q.affordance && p.kind == q.kind &&
                p.affordance_mapped == q.affordance_mapped && p.material == q.material && p.inferred == q.inferred)
        << where << " part " << i << ": " << p.part << "/" << p.affordance << "/" << p.material << " vs " << q.part << "/"
        << q.affordance << "/" << q.material;
  }
}

inline void ExpectSameGrasp(const GraspFeatures& a, const GraspFeatures& b, const std::string& where) {
  EXPECT_TRUE(a.grasp == b.grasp && a.part == b.part && a.affordance == b.affordance && a.kind == b.kind &&
              a.material == b.material && a.dense == b.dense && a.approach == b.approach && a.region == b.region &&
              a.protrusion == b.protrusion && a.along == b.along && a.site == b.site)
      << where << ": " << a.grasp << " on " << a.part << " (" << a.affordance << ", " << a.material << ") vs " << b.grasp
      << " on " << b.part << " (" << b.affordance << ", " << b.material << ")";
}

inline bool SameStatement(const kg::Statement& a, const kg::Statement& b) {
  return a.subject == b.subject && a.predicate == b.predicate && a.object == b.object &&
         a.provenance.origin == b.provenance.origin && a.provenance.source == b.provenance.source;
}

// Row for row: what every row says, its object, grasp and facts as statements; the groups.
// `facts` false: `got` was kept without its facts (KeptFacts::kNone): it must hold none.
inline void ExpectSameRows(const ExampleSet& got, const ExampleSet& want, const std::string& step, bool facts = true) {
  if (!facts) EXPECT_TRUE(got.facts.empty()) << step << ": " << got.facts.size() << " facts kept";
  ASSERT_EQ(got.size(), want.size()) << step;
  for (size_t r = 0; r < want.size(); ++r) {
    const Example &a = got.examples[r], &b = want.examples[r];
    const std::string where = step + ", row " + std::to_string(r);
    ASSERT_EQ(a.context, b.context) << where;
    EXPECT_EQ(a.label, b.label) << where;
    EXPECT_EQ(a.task, b.task) << where;
    EXPECT_EQ(a.state, b.state) << where;
    ExpectSameObject(got.object_of(r), want.object_of(r), where);
    ExpectSameGrasp(got.grasp_of(r), want.grasp_of(r), where);
    if (!facts) {
      EXPECT_TRUE(a.facts.empty()) << where;
      continue;
    }
    ASSERT_EQ(a.facts.size(), b.facts.size()) << where;
    for (size_t f = 0; f < a.facts.size(); ++f)
      EXPECT_TRUE(SameStatement(got.facts[a.facts[f]], want.facts[b.facts[f]]))
          << where << ", fact " << f << ": " << got.facts[a.facts[f]].subject.ToCompact() << " "
          << got.facts[a.facts[f]].predicate.ToCompact() << " vs " << want.facts[b.facts[f]].subject.ToCompact() << " "
          << want.facts[b.facts[f]].predicate.ToCompact();
  }
  ASSERT_EQ(got.contexts.size(), want.contexts.size()) << step;
  for (size_t c = 0; c < want.contexts.size(); ++c) {
    const ContextGroup &a = got.contexts[c], &b = want.contexts[c];
    EXPECT_TRUE(a.context == b.context && a.task == b.task && a.state == b.state && a.rows == b.rows)
        << step << ", context " << c << ": " << a.context << " vs " << b.context;
    ExpectSameObject(got.objects[a.object], want.objects[b.object], step + ", context " + a.context);
  }
}

}  // namespace cage::embeddings::testing
