#include "cage/kg/triple_store.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <iterator>
#include <random>
#include <set>
#include <tuple>

#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using vocab::Node;

TEST(TripleStore, AddDuplicateIsIdempotent) {
  auto store = TripleStore::InMemory(/*validate=*/false);
  Batch b;
  b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(b, &summary).ok());
  EXPECT_EQ(store->size(), 1u);
  EXPECT_EQ(summary.added, 1u);
  EXPECT_EQ(summary.unchanged, 1u);
}

// A new IRI or string that is not UTF-8 without NUL fails the whole batch, with or without
// schema validation, and changes nothing: its export would end at the NUL (found by fuzz_rdf).
TEST(TripleStore, TextThatCannotBeWrittenBackFailsTheBatch) {
  for (const bool validate : {false, true}) {
    auto store = TripleStore::InMemory(validate);
    Batch good;
    good.Add(Node("mug_1"), Node("name"), Term::String("mug"));
    ASSERT_TRUE(store->Apply(good).ok());
    const size_t triples = store->size(), terms = store->term_count();
    for (const std::string& bad : {std::string("mug\0one", 7), std::string("mug\xff"), std::string("mug\xc3")}) {
      Batch b;
      b.Add(Node("mug_1"), Node("name"), Term::String("fine"));
      b.Add(Node("mug_1"), Node("name"), Term::String(bad));
      const Status s = store->Apply(b);
      EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
      EXPECT_NE(s.message().find("object: contains"), std::string::npos) << s.message();
      EXPECT_EQ(store->size(), triples);
      EXPECT_EQ(store->term_count(), terms);
    }
    Batch iri;
    iri.Add(Term::Iri(std::string("https://w3id.org/cage/ns#a\0b", 28)), Node("name"), Term::String("x"));
    EXPECT_EQ(store->Apply(iri).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(store->size(), triples);
  }
}

TEST(TripleStore, MatchAnswersEveryBoundCombination) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  b.Add(Node("a"), Node("p"), Node("x"));
  b.Add(Node("a"), Node("q"), Node("x"));
  b.Add(Node("b"), Node("p"), Node("y"));
  ASSERT_TRUE(store->Apply(b).ok());
  auto id = [&](const char* n) { return store->Lookup(Node(n)); };
  EXPECT_EQ(store->Match(id("a"), std::nullopt, std::nullopt).size(), 2u);
  EXPECT_EQ(store->Match(std::nullopt, id("p"), std::nullopt).size(), 2u);
  EXPECT_EQ(store->Match(std::nullopt, std::nullopt, id("x")).size(), 2u);
  EXPECT_EQ(store->Match(id("a"), std::nullopt, id("x")).size(), 2u);
  EXPECT_EQ(store->Match(id("a"), id("p"), std::nullopt).size(), 1u);
  EXPECT_EQ(store->Match(std::nullopt, id("p"), id("y")).size(), 1u);
  EXPECT_EQ(store->Match(id("b"), id("p"), id("y")).size(), 1u);
  EXPECT_EQ(store->Match(std::nullopt, std::nullopt, std::nullopt).size(), 3u);
}

TEST(Reasoning, ClassDefaultsAreInferredWhenObjectListsNoParts) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  b.Add(Node("bowl_3"), Node("instanceOf"), Node("bowl"));
  b.Add(Node("bowl_3"), Node("material"), Node("plastic"));
  b.Add(Node("bowl"), Node("typicalPart"), Node("bowl_typical_contain"));
  b.Add(Node("bowl_typical_contain"), Node("affordance"), Node("contain"));
  ASSERT_TRUE(store->Apply(b).ok());
  auto parts = ObjectParts(*store, Node("bowl_3"));
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 1u);
  EXPECT_EQ((*parts)[0].affordance, Node("contain"));
  EXPECT_EQ((*parts)[0].provenance.origin, Origin::kInferred);
  ASSERT_TRUE((*parts)[0].material.has_value());
  EXPECT_EQ(*(*parts)[0].material, Node("plastic"));
  EXPECT_FALSE(ObjectParts(*store, Node("nope")).ok());
}


// Batches big enough for the index's counting sorts (thousands of rows against a few hundred
// terms), into an empty store and into a full one: every bound pattern answers as a std::set
// does, and POS / OSP patterns list their rows in index order.
TEST(TripleStore, LargeBatchesIndexEveryPermutation) {
  auto store = TripleStore::InMemory(false);
  std::set<std::tuple<int, int, int>> model;
  std::mt19937_64 rng(11);
  auto node = [](int i) { return Node("n" + std::to_string(i)); };
  for (int round = 0; round < 3; ++round) {
    Batch b;
    for (int k = 0; k < 6000; ++k) {
      const int s = static_cast<int>(rng() % 200), p = 1000 + static_cast<int>(rng() % 5), o = static_cast<int>(rng() % 200);
      if (round == 2 && rng() % 3 == 0) {
        b.Remove(node(s), node(p), node(o));
        model.erase({s, p, o});
      } else {
        b.Add(node(s), node(p), node(o));
        model.insert({s, p, o});
      }
    }
    ASSERT_TRUE(store->Apply(b).ok());
    ASSERT_EQ(store->size(), model.size()) << "round " << round;
  }
  auto id = [&](int i) { return *store->Lookup(node(i)); };
  for (int p = 1000; p < 1005; ++p)
    for (int o = 0; o < 200; o += 7) {
      std::vector<TermId> want;
      for (const auto& [a, b, c] : model)
        if (b == p && c == o) want.push_back(id(a));
      std::sort(want.begin(), want.end());
      std::vector<TermId> got;
      for (const auto& t : store->Match(std::nullopt, id(p), id(o))) got.push_back(t.s);
      EXPECT_EQ(got, want) << "(? n" << p << " n" << o << ")";
    }
  for (int o = 0; o < 200; o += 3) {
    std::vector<std::pair<TermId, TermId>> want;  // (s, p) in OSP order
    for (const auto& [a, b, c] : model)
      if (c == o) want.push_back({id(a), id(b)});
    std::sort(want.begin(), want.end());
    std::vector<std::pair<TermId, TermId>> got;
    for (const auto& t : store->Match(std::nullopt, std::nullopt, id(o))) got.push_back({t.s, t.p});
    EXPECT_EQ(got, want) << "(? ? n" << o << ")";
  }
  for (int p = 1000; p < 1005; ++p) {
    size_t want = 0;
    for (const auto& [a, b, c] : model) want += b == p;
    EXPECT_EQ(store->Count(std::nullopt, id(p), std::nullopt), want);
  }
}

TEST(TripleStore, RandomBatchesMatchAReferenceModel) {
  // Adds and removals in random batches; every pattern kind checked against a std::set.
  auto store = TripleStore::InMemory(false);
  std::set<std::tuple<int, int, int>> model;
  std::mt19937_64 rng(7);
  auto node = [](int i) { return Node("n" + std::to_string(i)); };
  for (int round = 0; round < 40; ++round) {
    Batch b;
    std::set<std::tuple<int, int, int>> next = model;
    for (int k = 0; k < 60; ++k) {
      int s = static_cast<int>(rng() % 30), p = static_cast<int>(rng() % 4), o = static_cast<int>(rng() % 30);
      if (rng() % 4 == 0) { b.Remove(node(s), node(100 + p), node(o)); next.erase({s, 100 + p, o}); }
      else { b.Add(node(s), node(100 + p), node(o)); next.insert({s, 100 + p, o}); }
    }
    ASSERT_TRUE(store->Apply(b).ok());
    model = next;
    ASSERT_EQ(store->size(), model.size());
  }
  auto id = [&](int i) { return store->Lookup(node(i)); };
  for (int s = 0; s < 30; ++s)
    for (int p = 100; p < 104; ++p) {
      size_t expect_sp = 0, expect_s = 0;
      for (const auto& [a, b, c] : model) { expect_sp += a == s && b == p; expect_s += a == s; }
      if (!id(s) || !id(p)) continue;
      EXPECT_EQ(store->Match(id(s), id(p), std::nullopt).size(), expect_sp);
      EXPECT_EQ(store->Count(id(s), id(p), std::nullopt), expect_sp);
      EXPECT_EQ(store->Count(id(s), std::nullopt, std::nullopt), expect_s);
    }
  for (int o = 0; o < 30; ++o) {
    if (!id(o)) continue;
    size_t expect_o = 0, expect_so = 0;
    for (const auto& [a, b, c] : model) { expect_o += c == o; expect_so += c == o && a == 3; }
    EXPECT_EQ(store->Match(std::nullopt, std::nullopt, id(o)).size(), expect_o);
    if (id(3)) EXPECT_EQ(store->Match(id(3), std::nullopt, id(o)).size(), expect_so);
  }
  // Full scan in SPO order, every triple present.
  auto all = store->Match(std::nullopt, std::nullopt, std::nullopt);
  ASSERT_EQ(all.size(), model.size());
  for (const auto& t : all) {
    Statement st = store->Decode(t);
    EXPECT_TRUE(model.count({std::stoi(st.subject.LocalName().substr(1)), std::stoi(st.predicate.LocalName().substr(1)),
                             std::stoi(st.object.LocalName().substr(1))}));
  }
}

TEST(TripleStore, ABatchOfManyNewTermsGivesEachTermOneId) {
  // More new terms than a batch's term table first holds (it grows while the ops are read), each
  // used by several ops: one id per term, every triple once, and the same batch again adds nothing.
  auto store = TripleStore::InMemory(false);
  auto node = [](int i) { return Node("n" + std::to_string(i)); };
  Batch b;
  for (int i = 0; i < 3000; ++i) {
    b.Add(node(i), Node("p"), Term::Integer(i % 700));
    b.Add(node(i), Node("q"), node((i * 7) % 3000));
  }
  ApplySummary first;
  ASSERT_TRUE(store->Apply(b, &first).ok());
  EXPECT_EQ(first.added, 6000u);
  std::set<TermId> ids;
  for (int i = 0; i < 3000; ++i) {
    auto id = store->Lookup(node(i));
    ASSERT_TRUE(id) << i;
    ids.insert(*id);
    EXPECT_EQ(store->Count(*id, std::nullopt, std::nullopt), 2u) << i;
    EXPECT_TRUE(store->Contains(node(i), Node("p"), Term::Integer(i % 700))) << i;
  }
  EXPECT_EQ(ids.size(), 3000u);
  ApplySummary again;
  ASSERT_TRUE(store->Apply(b, &again).ok());
  EXPECT_EQ(again.added, 0u);
  EXPECT_EQ(again.unchanged, 6000u);
}

TEST(TripleStore, TermsOfEveryKindAreDistinctAndFound) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  const Term objects[] = {Term::String("1"), Term::Integer(1), Term::Double(1.0), Term::FloatVector({1.0f}), Node("1"),
                          Term::Double(-0.0), Term::FloatVector({}), Term::String("")};
  for (const Term& o : objects) b.Add(Node("s"), Node("p"), o);
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(store->size(), 8u);
  for (const Term& o : objects) EXPECT_TRUE(store->Contains(Node("s"), Node("p"), o)) << o.ToNTriples();
  EXPECT_FALSE(store->Contains(Node("s"), Node("p"), Term::Integer(2)));
}

// A batch keeps each distinct term once; every op still reads back exactly the terms it was
// given. Terms are one when bit-exact the same, as in the store's dictionary: 0.0 and -0.0, an
// Integer 1 and a Double 1.0, the String "1" and the IRI "1" stay apart.
TEST(Batch, RepeatedTermsAreKeptOnce) {
  const Term objects[] = {Term::String("1"), Term::Integer(1), Term::Double(1.0), Node("1"),
                          Term::Double(0.0), Term::Double(-0.0), Term::FloatVector({0.0f}),
                          Term::FloatVector({-0.0f}), Term::FloatVector({}), Term::String(""),
                          Term::Integer(-(int64_t{1} << 62)), Term::String("mug \"one\"\n")};
  constexpr int kSubjects = 40;  // more distinct terms than the table's first size: it grows
  auto subject = [](int i) { return Node("s" + std::to_string(i)); };
  const Term predicates[] = {Node("p"), Node("q")};
  struct Given { Batch::Op::Kind kind; Term s, p, o; std::string source; int line; };
  std::vector<Given> given;
  Batch b;
  for (int round = 0; round < 3; ++round)  // every op three times: duplicate ops stay ops
    for (int i = 0; i < kSubjects; ++i)
      for (const Term& p : predicates)
        for (const Term& o : objects) {
          const std::string source = "src:" + std::to_string(i % 3);
          if (i % 5 == 4) {
            b.Remove(subject(i), p, o, {"f.csv", i});
            given.push_back({Batch::Op::Kind::kRemove, subject(i), p, o, "", i});
          } else {
            b.Add(subject(i), p, o, {Origin::kAsserted, source}, {"f.csv", i});
            given.push_back({Batch::Op::Kind::kAdd, subject(i), p, o, source, i});
          }
        }
  ASSERT_EQ(b.size(), given.size());
  const size_t distinct = kSubjects + std::size(predicates) + std::size(objects);
  EXPECT_EQ(b.terms().size(), distinct);
  // Bit-exact equality, field by field (Term's operator== compares lexical forms).
  auto same = [](const Term& a, const Term& t) {
    return a.kind() == t.kind() && a.text() == t.text() && a.integer() == t.integer() &&
           std::bit_cast<uint64_t>(a.real()) == std::bit_cast<uint64_t>(t.real()) &&
           a.vector().size() == t.vector().size() &&
           std::equal(a.vector().begin(), a.vector().end(), t.vector().begin(),
                      [](float x, float y) { return std::bit_cast<uint32_t>(x) == std::bit_cast<uint32_t>(y); });
  };
  for (size_t i = 0; i < given.size(); ++i) {
    const Batch::Op& op = b.ops()[i];
    EXPECT_EQ(op.kind, given[i].kind) << i;
    EXPECT_TRUE(same(b.subject(op), given[i].s)) << i;
    EXPECT_TRUE(same(b.predicate(op), given[i].p)) << i;
    EXPECT_TRUE(same(b.object(op), given[i].o)) << i << " " << given[i].o.ToNTriples();
    EXPECT_TRUE(same(b.term(op.o), given[i].o)) << i;
    EXPECT_EQ(b.provenance(op).source, given[i].source) << i;
    EXPECT_EQ(b.where(op).file, "f.csv") << i;
    EXPECT_EQ(b.where(op).line, given[i].line) << i;
  }
  // Each distinct term once: every term found at its own index, none twice.
  for (uint32_t k = 0; k < b.terms().size(); ++k) {
    auto found = b.Find(b.term(k));
    ASSERT_TRUE(found) << k;
    EXPECT_EQ(*found, k) << b.term(k).ToNTriples();
  }
  for (const Term& o : objects) EXPECT_TRUE(b.Find(o)) << o.ToNTriples();
  EXPECT_FALSE(b.Find(Term::Integer(2)));
  EXPECT_FALSE(b.Find(Term::FloatVector({1.0f})));
  // Applied, the batch means what its ops say.
  auto store = TripleStore::InMemory(/*validate=*/false);
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(b, &summary).ok());
  const size_t added_subjects = kSubjects - kSubjects / 5;
  EXPECT_EQ(summary.added, added_subjects * std::size(predicates) * std::size(objects));
  EXPECT_EQ(summary.unchanged, 2 * summary.added);
  for (const Term& o : objects) {
    EXPECT_TRUE(store->Contains(subject(0), Node("q"), o)) << o.ToNTriples();
    EXPECT_FALSE(store->Contains(subject(4), Node("q"), o)) << o.ToNTriples();
  }
  b.Clear();
  EXPECT_TRUE(b.terms().empty());
  EXPECT_FALSE(b.Find(Node("p")));
}

// What a batch's ops mean does not depend on how the batch keeps their terms: ops replay in
// order per triple (a removal sees the store's terms and those an earlier addition of the batch
// introduced), duplicates count as unchanged, provenance and location are each op's own.
TEST(Batch, OpsMeanTheSameWhateverOpNamedATermFirst) {
  auto store = TripleStore::InMemory(/*validate=*/false);
  Batch first;
  first.Add(Node("a"), Node("p"), Node("x"));
  ASSERT_TRUE(store->Apply(first).ok());
  Batch b;
  b.Remove(Node("a"), Node("p"), Node("x"));  // stored: removed, then added again
  b.Add(Node("a"), Node("p"), Node("x"));
  b.Add(Node("a"), Node("p"), Node("y"));      // new, added then removed: no change
  b.Remove(Node("a"), Node("p"), Node("y"));
  b.Remove(Node("a"), Node("p"), Node("z"));   // new, removed before it is added: added
  b.Add(Node("a"), Node("p"), Node("z"));
  b.Add(Node("b"), Node("p"), Node("x"), {Origin::kAsserted, "src:one"});
  b.Add(Node("b"), Node("p"), Node("x"), {Origin::kInferred, "src:two"});  // duplicate: the first wins
  b.Add(Node("b"), Node("q"), Node("x"), {Origin::kInferred, "rule:two"});
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(b, &summary).ok());
  EXPECT_EQ(summary.added, 3u);      // a p z, b p x, b q x
  EXPECT_EQ(summary.unchanged, 2u);  // a p x re-added, b p x again
  EXPECT_EQ(summary.removed, 0u);
  EXPECT_TRUE(store->Contains(Node("a"), Node("p"), Node("x")));
  EXPECT_FALSE(store->Contains(Node("a"), Node("p"), Node("y")));
  EXPECT_FALSE(store->Lookup(Node("y"))) << "a term only a cancelled addition used is not stored";
  EXPECT_TRUE(store->Contains(Node("a"), Node("p"), Node("z")));
  for (const Statement& st : store->StatementsAbout(Node("b")))
    EXPECT_EQ(st.provenance.source, st.predicate == Node("p") ? "src:one" : "rule:two");
  // A stored triple removed is gone; a new one added, removed and added again is added once.
  Batch c;
  c.Add(Node("c"), Node("p"), Node("x"));
  c.Remove(Node("a"), Node("p"), Node("x"));
  c.Remove(Node("c"), Node("p"), Node("x"));
  c.Add(Node("c"), Node("p"), Node("x"));
  ASSERT_TRUE(store->Apply(c, &summary).ok());
  EXPECT_EQ(summary.added, 1u);
  EXPECT_EQ(summary.removed, 1u);
  EXPECT_FALSE(store->Contains(Node("a"), Node("p"), Node("x")));
  EXPECT_TRUE(store->Contains(Node("c"), Node("p"), Node("x")));
  // Bad text named first by a removal and then by an addition: the addition is the culprit.
  Batch bad;
  bad.Remove(Node("a"), Node("name"), Term::String(std::string("x\0y", 3)), {"f.csv", 3});
  bad.Add(Node("a"), Node("name"), Term::String(std::string("x\0y", 3)), {}, {"f.csv", 7});
  const Status s = store->Apply(bad);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message().rfind("f.csv:7: object", 0), 0u) << s.message();
}

TEST(TripleStore, ProvenanceIsKeptPerTripleAndFirstWins) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  b.Add(Node("a"), Node("p"), Node("x"), {Origin::kAsserted, "src:one"});
  b.Add(Node("a"), Node("p"), Node("y"), {Origin::kInferred, "rule:two"});
  ASSERT_TRUE(store->Apply(b).ok());
  Batch again;
  again.Add(Node("a"), Node("p"), Node("x"), {Origin::kInferred, "src:later"});
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(again, &summary).ok());
  EXPECT_EQ(summary.unchanged, 1u);
  auto stmts = store->StatementsAbout(Node("a"));
  ASSERT_EQ(stmts.size(), 2u);
  for (const auto& st : stmts) {
    if (st.object == Node("x")) EXPECT_EQ(st.provenance.source, "src:one");
    else EXPECT_EQ(st.provenance.origin, Origin::kInferred);
  }
  EXPECT_EQ(store->StatementsMentioning(Node("y")).size(), 1u);
  auto counts = store->PredicateCounts();
  ASSERT_EQ(counts.size(), 1u);
  EXPECT_EQ(counts[0].second, 2u);
}

TEST(Reasoning, AssertedPartsWithMaterialsAndEvidence) {
  auto store = TripleStore::InMemory();
  Batch b;
  b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1"), Node("material"), Node("ceramic"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1"), Node("hasPart"), Node("mug_1_handle"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1_handle"), Node("affordance"), Node("handle"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1"), Node("hasPart"), Node("mug_1_body"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1_body"), Node("affordance"), Node("contain"), {Origin::kAsserted, "test"});
  b.Add(Node("mug_1_body"), Node("material"), Node("glass"), {Origin::kAsserted, "test"});
  b.Add(Node("mug"), Node("typicalPart"), Node("mug_typical_rim"));  // ignored: the mug lists parts
  b.Add(Node("g"), Node("graspOf"), Node("mug_1"));
  b.Add(Node("g"), Node("onPart"), Node("mug_1_handle"), {Origin::kInferred, "datasets:geometry"});
  ASSERT_TRUE(store->Apply(b).ok());
  auto parts = ObjectParts(*store, Node("mug_1"));
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 2u);
  for (const PartFact& p : *parts) {
    EXPECT_EQ(p.provenance.origin, Origin::kAsserted);
    EXPECT_EQ(p.provenance.source, "test");
    ASSERT_TRUE(p.material.has_value());
    if (p.part == Node("mug_1_handle")) {
      EXPECT_EQ(p.affordance, Node("handle"));
      EXPECT_EQ(*p.material, Node("ceramic"));  // inherited from the object
      EXPECT_EQ(p.evidence.back().provenance.source, "rule:objectMaterial");
      EXPECT_EQ(p.evidence.back().provenance.origin, Origin::kInferred);
    } else {
      EXPECT_EQ(*p.material, Node("glass"));  // its own
      EXPECT_EQ(p.evidence.size(), 3u);       // hasPart, affordance, material
    }
  }
  auto gp = GraspPart(*store, Node("g"));
  ASSERT_TRUE(gp.ok());
  ASSERT_TRUE(gp->has_value());
  EXPECT_EQ((*gp)->part, Node("mug_1_handle"));
  EXPECT_EQ((*gp)->provenance.source, "datasets:geometry");
  EXPECT_EQ((*gp)->material.value(), Node("ceramic"));
  EXPECT_EQ(ObjectClassOf(*store, Node("mug_1")).value(), Node("mug"));
  EXPECT_EQ(ObjectClassOf(*store, Node("mug")).status().code(), StatusCode::kNotFound);
}

TEST(Reasoning, SuperclassDefaultsNearestFirst) {
  auto store = TripleStore::InMemory();
  Batch b;
  b.Add(Node("obj"), Node("instanceOf"), Node("teacup"));
  b.Add(Node("teacup"), Node("subClassOf"), Node("cup"));
  b.Add(Node("cup"), Node("subClassOf"), Node("container"));
  b.Add(Node("container"), Node("typicalPart"), Node("container_body"));
  b.Add(Node("container_body"), Node("affordance"), Node("contain"));
  b.Add(Node("cup"), Node("typicalPart"), Node("cup_handle"));
  b.Add(Node("cup_handle"), Node("affordance"), Node("handle"));
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(SuperClassesOf(*store, Node("teacup")), (std::vector<Term>{Node("cup"), Node("container")}));
  auto parts = ObjectParts(*store, Node("obj"));
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 1u);  // the nearest class with defaults (cup), not container too
  EXPECT_EQ((*parts)[0].part, Node("cup_handle"));
  EXPECT_EQ((*parts)[0].provenance.source, "rule:typicalPart(cage:cup)");
  EXPECT_FALSE((*parts)[0].material.has_value());
  // The inferred hasPart link is part of the evidence, marked inferred.
  EXPECT_EQ((*parts)[0].evidence.front().predicate, Node("hasPart"));
  EXPECT_EQ((*parts)[0].evidence.front().provenance.origin, Origin::kInferred);
}

}  // namespace
}  // namespace cage::kg
