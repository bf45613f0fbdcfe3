// Schema validation: each kind of violation is rejected with file:line and the reason, and the
// rejected batch changes nothing.
#include "cage/kg/schema.h"

#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using vocab::Node;

// A valid little graph: a mug with a handle part, a context and one label.
Batch ValidBatch() {
  Batch b;
  auto add = [&](Term s, Term p, Term o, int line) { b.Add(std::move(s), std::move(p), std::move(o), {}, {"base.ttl", line}); };
  add(Node("pour"), vocab::Type(), Node("Task"), 1);
  add(Node("mug"), vocab::Type(), Node("ObjectClass"), 2);
  add(Node("mug_1"), Node("instanceOf"), Node("mug"), 3);
  add(Node("mug_1"), Node("hasPart"), Node("mug_1_part_0"), 4);
  add(Node("mug_1_part_0"), Node("affordance"), Node("handle"), 5);
  add(Node("mug_1_part_0"), Node("material"), Node("ceramic"), 6);
  add(Node("mug_1_grasp_0"), Node("graspOf"), Node("mug_1"), 7);
  add(Node("mug_1_grasp_0"), Node("onPart"), Node("mug_1_part_0"), 8);
  add(Node("ctx_1"), Node("task"), Node("pour"), 9);
  add(Node("ctx_1"), Node("object"), Node("mug_1"), 10);
  add(Node("lbl_1"), Node("context"), Node("ctx_1"), 11);
  add(Node("lbl_1"), Node("grasp"), Node("mug_1_grasp_0"), 12);
  add(Node("lbl_1"), Node("label"), Term::Integer(1), 13);
  return b;
}

// Applies `bad` on top of the valid graph and checks: rejected as a schema violation whose
// message starts with "bad.ttl:<line>:" and contains `reason`; the store is unchanged.
void ExpectRejected(const Batch& bad, int line, const std::string& reason) {
  auto store = TripleStore::InMemory();
  ASSERT_TRUE(store->Apply(ValidBatch()).ok());
  const size_t before = store->size(), terms_before = store->term_count();
  Status s = store->Apply(bad);
  ASSERT_FALSE(s.ok()) << "accepted a batch that should violate: " << reason;
  EXPECT_EQ(s.code(), StatusCode::kSchemaViolation) << s.ToString();
  EXPECT_EQ(s.message().rfind("bad.ttl:" + std::to_string(line) + ": ", 0), 0u) << s.message();
  EXPECT_NE(s.message().find(reason), std::string::npos) << s.message();
  EXPECT_EQ(store->size(), before);
  EXPECT_EQ(store->term_count(), terms_before);
  // Nothing of the batch is visible, including its valid triples.
  for (const auto& op : bad.ops()) {
    if (op.kind == Batch::Op::Kind::kAdd && bad.subject(op) == Node("fresh_ok"))
      EXPECT_FALSE(store->Contains(bad.subject(op), bad.predicate(op), bad.object(op)));
  }
}

// A batch with one valid new triple first (which must not survive) and the bad one on `line`.
Batch WithBad(Term s, Term p, Term o, int line) {
  Batch b;
  b.Add(Node("fresh_ok"), Node("name"), Term::String("should not survive"), {}, {"bad.ttl", 1});
  b.Add(std::move(s), std::move(p), std::move(o), {}, {"bad.ttl", line});
  return b;
}

// LocalName undoes Expand for the cage: namespace, in every spelling a request may use.
TEST(Vocabulary, LocalNameIsTheInverseOfExpandForTheCageNamespace) {
  for (const char* t : {"cage:pour", "https://w3id.org/cage/ns#pour", "<https://w3id.org/cage/ns#pour>", "pour"})
    EXPECT_EQ(vocab::LocalName(t), "pour") << t;
  EXPECT_EQ(vocab::LocalName(vocab::Expand("cage:hasPart")), "hasPart");
  EXPECT_EQ(vocab::LocalName("rdf:type"), "rdf:type");
  EXPECT_EQ(vocab::LocalName("http://example.org/x"), "http://example.org/x");
  EXPECT_EQ(vocab::LocalName("<https://w3id.org/cage/ns#"), "<https://w3id.org/cage/ns#");  // no closing '>'
  EXPECT_EQ(vocab::LocalName(""), "");
}

TEST(Vocabulary, NameDistanceCountsHalfStepsForLookAlikes) {
  EXPECT_EQ(vocab::NameDistance("hasPart", "hasPart"), 0u);
  EXPECT_EQ(vocab::NameDistance("haspart", "hasPart"), 1u);  // case
  EXPECT_EQ(vocab::NameDistance("obj_l", "obj_1"), 1u);      // l / 1
  EXPECT_EQ(vocab::NameDistance("hasPrt", "hasPart"), 2u);   // one insertion
  EXPECT_EQ(vocab::NameDistance("", "abc"), 6u);
  EXPECT_LT(vocab::NameDistance("obj_l", "obj_1"), vocab::NameDistance("obj_l", "obj_2"));
}

TEST(Schema, BuiltinParsesAndDeclaresEveryVocabularyConstant) {
  const Schema& schema = Schema::Builtin();
  EXPECT_GE(schema.classes().size(), 10u);
  // Every constant in vocabulary.h, read from the header itself so a new constant cannot be
  // forgotten: `inline constexpr std::string_view kX = "name";` (namespace/prefix/IRIs skipped).
  std::ifstream in(std::string(CAGE_SOURCE_DIR) + "/kg/include/cage/kg/vocabulary.h");
  ASSERT_TRUE(in) << "cannot read vocabulary.h";
  std::stringstream text;
  text << in.rdbuf();
  std::regex constant(R"re(constexpr std::string_view (k\w+) = "([A-Za-z_]+)")re");
  int checked = 0;
  std::string src = text.str();
  for (std::sregex_iterator it(src.begin(), src.end(), constant), end; it != end; ++it) {
    const std::string name = (*it)[1], local = (*it)[2];
    if (name == "kPrefix") continue;
    EXPECT_TRUE(schema.IsDeclared(vocab::Iri(local))) << name << " = cage:" << local << " is not declared in cage.ttl";
    ++checked;
  }
  EXPECT_GE(checked, 31);
  // And the embedded text is the shipped file.
  std::ifstream ttl(std::string(CAGE_SOURCE_DIR) + "/kg/vocab/cage.ttl");
  std::stringstream ttl_text;
  ttl_text << ttl.rdbuf();
  EXPECT_EQ(std::string(Schema::BuiltinTurtle()), ttl_text.str());
}

TEST(Schema, RulesComeFromTheTurtle) {
  const Schema& schema = Schema::Builtin();
  const auto* label = schema.predicate(vocab::Iri("label"));
  ASSERT_NE(label, nullptr);
  EXPECT_EQ(label->literal_kind, TermKind::kInteger);
  EXPECT_EQ(label->min_value.value_or(99), -1);
  EXPECT_EQ(label->max_value.value_or(99), 1);
  EXPECT_EQ(label->max_cardinality.value_or(0), 1);
  EXPECT_EQ(schema.predicate(vocab::Iri("esf"))->vector_length.value_or(0), 640u);
  EXPECT_EQ(*schema.predicate(vocab::Iri("hasPart"))->domain, vocab::Iri("Object"));
  EXPECT_TRUE(schema.ClassMask(vocab::Iri("Part")) & schema.ClassMask(vocab::Iri("MaterialBearer")));
  EXPECT_EQ(schema.Suggest(vocab::Iri("hasPrt")).value_or(""), vocab::Iri("hasPart"));
}

TEST(Schema, FromTurtleReportsFileAndLine) {
  auto bad = Schema::FromTurtle("@prefix cage: <https://w3id.org/cage/ns#> .\n"
                                "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
                                "cage:p a <http://www.w3.org/1999/02/22-rdf-syntax-ns#Property> ;\n"
                                "  rdfs:domain cage:Nope .\n",
                                "mini.ttl");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("mini.ttl:4"), std::string::npos) << bad.status().message();
}

TEST(Schema, ValidGraphIsAcceptedAndClassesAreInferred) {
  auto store = TripleStore::InMemory();
  ASSERT_TRUE(store->Apply(ValidBatch()).ok());
  auto classes = store->ClassesOf(Node("mug_1_part_0"));
  EXPECT_NE(std::find(classes.begin(), classes.end(), vocab::Iri("Part")), classes.end());
  classes = store->ClassesOf(Node("handle"));
  EXPECT_NE(std::find(classes.begin(), classes.end(), vocab::Iri("Affordance")), classes.end());
  EXPECT_NE(store->schema(), nullptr);
}

TEST(Schema, RejectsUnknownPredicateWithSuggestion) {
  ExpectRejected(WithBad(Node("mug_1"), Node("hasPrt"), Node("x"), 7), 7, "unknown predicate cage:hasPrt (did you mean cage:hasPart?)");
}

TEST(Schema, RejectsUnknownClass) {
  ExpectRejected(WithBad(Node("x"), vocab::Type(), Node("Objekt"), 3), 3, "unknown class cage:Objekt");
}

TEST(Schema, RejectsLiteralSubject) {
  ExpectRejected(WithBad(Term::String("mug"), Node("name"), Term::String("x"), 4), 4, "subject must be an IRI");
}

TEST(Schema, RejectsDomainViolation) {
  // mug_1 is an Object (instanceOf); cage:affordance's domain is Part.
  ExpectRejected(WithBad(Node("mug_1"), Node("affordance"), Node("handle"), 9), 9,
                 "cage:mug_1 would be a cage:Part (subject of cage:affordance, rdfs:domain) but it is already a cage:Object");
}

TEST(Schema, RejectsRangeViolation) {
  // A Part used as the object of a context.
  ExpectRejected(WithBad(Node("ctx_2"), Node("object"), Node("mug_1_part_0"), 11), 11,
                 "cage:mug_1_part_0 would be a cage:Object (object of cage:object, rdfs:range) but it is already a cage:Part");
  // rdf:type conflicting with the implied class.
  ExpectRejected(WithBad(Node("pour"), vocab::Type(), Node("Material"), 2), 2, "exclusive");
}

TEST(Schema, RejectsLiteralTypeViolations) {
  ExpectRejected(WithBad(Node("lbl_2"), Node("label"), Term::String("1"), 5), 5, "cage:label needs a xsd:integer literal, got the string \"1\"");
  ExpectRejected(WithBad(Node("mug_1"), Node("hasPart"), Term::String("p"), 6), 6, "cage:hasPart needs an IRI object");
  ExpectRejected(WithBad(Node("mug_1"), Node("name"), Node("mug"), 7), 7, "cage:name needs a xsd:string literal, got the IRI cage:mug");
  ExpectRejected(WithBad(Node("mug_1"), Node("esf"), Term::FloatVector({1, 2, 3}), 8), 8, "cage:esf needs 640 elements, got 3");
}

TEST(Schema, RejectsLabelOutOfRange) {
  Batch b = WithBad(Node("lbl_2"), Node("label"), Term::Integer(2), 14);
  ExpectRejected(b, 14, "cage:label value 2 is outside [-1, 1]");
}

TEST(Schema, RejectsMaxCardinality) {
  ExpectRejected(WithBad(Node("mug_1_part_0"), Node("affordance"), Node("contain"), 21), 21,
                 "cage:mug_1_part_0 would have 2 values of cage:affordance (cage:handle, cage:contain); at most 1 allowed");
  ExpectRejected(WithBad(Node("mug_1_grasp_0"), Node("onPart"), Node("mug_1_part_1"), 22), 22, "values of cage:onPart");
  ExpectRejected(WithBad(Node("lbl_1"), Node("label"), Term::Integer(0), 23), 23, "values of cage:label");
}

TEST(Schema, RejectsLabelWithoutValue) {
  Batch b;
  b.Add(Node("fresh_ok"), Node("name"), Term::String("x"), {}, {"bad.ttl", 1});
  b.Add(Node("lbl_9"), Node("context"), Node("ctx_1"), {}, {"bad.ttl", 30});
  b.Add(Node("lbl_9"), Node("grasp"), Node("mug_1_grasp_0"), {}, {"bad.ttl", 31});
  ExpectRejected(b, 30, "cage:lbl_9 is a cage:Label but has 0 values of cage:label; at least 1 required");
  // Removing the only value of an existing label is a violation too.
  Batch r;
  r.Remove(Node("lbl_1"), Node("label"), Term::Integer(1), {"bad.ttl", 40});
  ExpectRejected(r, 40, "cage:lbl_1 is a cage:Label but has 0 values of cage:label");
}

TEST(Schema, ReplacingAValueInOneBatchIsAllowed) {
  auto store = TripleStore::InMemory();
  ASSERT_TRUE(store->Apply(ValidBatch()).ok());
  Batch b;
  b.Remove(Node("lbl_1"), Node("label"), Term::Integer(1));
  b.Add(Node("lbl_1"), Node("label"), Term::Integer(-1));
  ApplySummary summary;
  Status s = store->Apply(b, &summary);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(summary.added, 1u);
  EXPECT_EQ(summary.removed, 1u);
  EXPECT_EQ(store->Object(Node("lbl_1"), Node("label")).value(), Term::Integer(-1));
}

TEST(Schema, ValidationOffAcceptsAnything) {
  auto store = TripleStore::InMemory(/*validate=*/false);
  Batch b;
  b.Add(Node("mug_1"), Node("hasPrt"), Term::String("x"));
  EXPECT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(store->schema(), nullptr);
}

}  // namespace
}  // namespace cage::kg
