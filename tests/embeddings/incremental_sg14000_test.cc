// IncrementalExamples on SG14000-R (../shared/datasets/sg14000; skips with a message when absent):
// teaches into existing and new contexts, a corrected label and an object's material changed,
// each followed incrementally and compared with a full walk row for row. Prints (never
// asserts) the time of an update against the full walk.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>

#include "cage/datasets/sg14000.h"
#include "cage/embeddings/incremental_examples.h"
#include "cage/kg/vocabulary.h"
#include "example_set_compare.h"
#include "test_data.h"

namespace cage::embeddings {
namespace {

namespace v = kg::vocab;
kg::Term N(const std::string& local) { return v::Node(local); }

TEST(IncrementalExamplesSg14000, FollowsTeachesACorrectionAndAMaterialRowForRow) {
  CAGE_REQUIRE_DATA(::cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = ::cage::testing::Sg14000Dir(), .assign_grasp_parts = true});
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  auto examples = IncrementalExamples::Extract(*store, {}, nullptr, KeptFacts::kAll);
  ASSERT_TRUE(examples.ok()) << examples.status().ToString();
  const kg::Provenance prov{kg::Origin::kAsserted, "teach:test"};
  double update_ms = 0, walk_ms = 0;
  for (int k = 0; k < 6; ++k) {
    kg::Batch b;
    const std::string object = "sg14000_obj_" + std::to_string(k);
    const kg::Term grasp = N(object + "_grasp_" + std::to_string(k));
    if (k % 2 == 0) {  // a pair labelled already: its label takes another value (as ApplyTeach does)
      const kg::Term l = store->Subjects(N(std::string(v::kGraspP)), grasp).front();
      const kg::Term old = *store->Object(l, N(std::string(v::kLabelValue)));
      b.Remove(l, N(std::string(v::kLabelValue)), old);
      b.Add(l, N(std::string(v::kLabelValue)), kg::Term::Integer(old.integer() == 1 ? -1 : 1), prov);
      b.Add(l, N(std::string(v::kSource)), kg::Term::String("teach:test"), prov);
    } else {  // a new context, as `cage teach` makes for a (task, state) the graph lacks for the object
      const std::string ctx = "taught_ctx_test_" + std::to_string(k);
      const std::string label = "taught_label_test_" + std::to_string(k);
      b.Add(N(ctx), v::Type(), N(std::string(v::kContext)), prov);
      b.Add(N(ctx), N(std::string(v::kTaskP)), N("handover"), prov);
      b.Add(N(ctx), N(std::string(v::kObjectP)), N(object), prov);
      b.Add(N(label), v::Type(), N(std::string(v::kLabel)), prov);
      b.Add(N(label), N(std::string(v::kContextP)), N(ctx), prov);
      b.Add(N(label), N(std::string(v::kGraspP)), grasp, prov);
      b.Add(N(label), N(std::string(v::kLabelValue)), kg::Term::Integer(k % 3 - 1), prov);
    }
    ASSERT_TRUE(store->Apply(b).ok());
    auto update = (*examples)->Update(*store);
    ASSERT_TRUE(update.ok()) << update.status().ToString();
    EXPECT_FALSE(update->full) << update->reason;
    EXPECT_GE(update->changed_rows.size(), 1u) << update->ToString();
    update_ms += update->seconds * 1e3;
    const auto t = std::chrono::steady_clock::now();
    auto want = ExtractExamples(*store);
    walk_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
    ASSERT_TRUE(want.ok());
    testing::ExpectSameRows((*examples)->set(), *want, "teach " + std::to_string(k));
    if (HasFailure()) return;
  }
  std::printf("SG14000-R (%zu rows): an update after one label %.2f ms, a full walk %.1f ms (means of 6)\n",
              (*examples)->set().size(), update_ms / 6, walk_ms / 6);

  // A correction of an imported label's value, and an object's material changed.
  kg::Batch fix;
  const kg::Term l = store->Subjects(N(std::string(v::kContextP)), store->Subjects(N(std::string(v::kObjectP)), N("sg14000_obj_3")).front()).front();
  for (const kg::Term& value : store->Objects(l, N(std::string(v::kLabelValue)))) fix.Remove(l, N(std::string(v::kLabelValue)), value);
  fix.Add(l, N(std::string(v::kLabelValue)), kg::Term::Integer(1), prov);
  for (const kg::Term& m : store->Objects(N("sg14000_obj_4"), N(std::string(v::kMaterialP)))) fix.Remove(N("sg14000_obj_4"), N(std::string(v::kMaterialP)), m);
  fix.Add(N("sg14000_obj_4"), N(std::string(v::kMaterialP)), N("glass"), prov);
  ASSERT_TRUE(store->Apply(fix).ok());
  auto update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok()) << update.status().ToString();
  EXPECT_FALSE(update->full) << update->reason;
  EXPECT_GE(update->objects, 1u);
  auto want = ExtractExamples(*store);
  ASSERT_TRUE(want.ok());
  testing::ExpectSameRows((*examples)->set(), *want, "correction and material");
}

}  // namespace
}  // namespace cage::embeddings
