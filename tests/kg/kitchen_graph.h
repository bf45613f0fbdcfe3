// The small kitchen graph the query tests run over (query_test: the pattern queries;
// sparql_test: SPARQL): five mugs cage:mug_0..4, each with a handle and a body (of glass or
// ceramic) and a name, and a bowl with a body.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg::testing {

struct KitchenOptions {
  std::string name = "mug number ";  // mug i's cage:name: this, then i
  bool grasps = false;               // a grasp per mug: cage:mug_i_grasp, cage:graspIndex i
};

inline std::unique_ptr<TripleStore> KitchenGraph(const KitchenOptions& options = {}) {
  using vocab::Node;
  auto store = TripleStore::InMemory();
  Batch b;
  for (int i = 0; i < 5; ++i) {
    std::string obj = "mug_" + std::to_string(i);
    b.Add(Node(obj), Node("instanceOf"), Node("mug"));
    b.Add(Node(obj), Node("hasPart"), Node(obj + "_handle"));
    b.Add(Node(obj + "_handle"), Node("affordance"), Node("handle"));
    b.Add(Node(obj), Node("hasPart"), Node(obj + "_body"));
    b.Add(Node(obj + "_body"), Node("affordance"), Node("contain"));
    b.Add(Node(obj + "_body"), Node("material"), Node(i % 2 ? "ceramic" : "glass"));
    b.Add(Node(obj), Node("name"), Term::String(options.name + std::to_string(i)));
    if (options.grasps) {
      b.Add(Node(obj + "_grasp"), Node("graspOf"), Node(obj));
      b.Add(Node(obj + "_grasp"), Node("graspIndex"), Term::Integer(i));
    }
  }
  b.Add(Node("bowl_0"), Node("instanceOf"), Node("bowl"));
  b.Add(Node("bowl_0"), Node("hasPart"), Node("bowl_0_body"));
  b.Add(Node("bowl_0_body"), Node("affordance"), Node("contain"));
  EXPECT_TRUE(store->Apply(b).ok());
  return store;
}

}  // namespace cage::kg::testing
