// cage::kg::Schema — the rules every validated batch must satisfy, read from the CAGE
// vocabulary file kg/vocab/cage.ttl (embedded into cage_kg at build time).
//
//   const Schema& schema = Schema::Builtin();
//   if (const auto* rule = schema.predicate(vocab::Iri("label"))) rule->max_value;  // 1
//
// Rules (docs/knowledge-graph.md, "Schema rules"):
//   * subjects are IRIs; a cage: predicate must be declared; rdf:type objects in cage: must be
//     declared classes; other namespaces' predicates are accepted unchecked (open world);
//   * a node's classes are its rdf:type classes PLUS the rdfs:domain of every predicate it is
//     the subject of and the rdfs:range of every predicate it is the object of, closed over
//     rdfs:subClassOf. A node may belong to at most one `cage:exclusive` class (so using
//     cage:affordance on an Object, or a Part as a Context's cage:object, is rejected);
//   * literal ranges are exact (xsd:integer, xsd:double, xsd:string, cage:floatVector) with
//     optional cage:minValue / cage:maxValue / cage:vectorLength; class ranges need an IRI;
//   * cage:maxCardinality per subject; cage:minCardinality for every member of the domain that
//     the batch touches (e.g. a Label needs its context, grasp and label value).
// TripleStore::Apply enforces them when StoreOptions::validate is set.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/term.h"

namespace cage::kg {

class Schema {
 public:
  struct ClassRule {
    std::string iri;
    bool exclusive = false;                 // cage:exclusive true
    std::vector<std::string> superclasses;  // direct rdfs:subClassOf
    std::string comment;
    int bit = 0;                            // position in class masks
  };

  struct PredicateRule {
    enum class Range { kAny, kClass, kLiteral };
    std::string iri;
    std::optional<std::string> domain;  // class IRI
    Range range_kind = Range::kAny;
    std::string range;                  // class IRI or datatype IRI
    TermKind literal_kind = TermKind::kString;  // when range_kind == kLiteral
    std::optional<int> max_cardinality, min_cardinality;
    std::optional<double> min_value, max_value;
    std::optional<size_t> vector_length;
    std::string comment;
  };

  // The schema parsed from the embedded kg/vocab/cage.ttl (parsed once, thread-safe).
  static const Schema& Builtin();
  // The embedded Turtle text itself.
  static std::string_view BuiltinTurtle();
  // Parses a schema in the cage.ttl dialect; errors name `source_name` and the line.
  static StatusOr<Schema> FromTurtle(std::string_view text, const std::string& source_name);

  const ClassRule* class_rule(std::string_view iri) const;
  const PredicateRule* predicate(std::string_view iri) const;
  bool IsAnnotation(std::string_view iri) const;  // cage:maxCardinality etc.
  bool IsDeclared(std::string_view iri) const;    // class, predicate, datatype or annotation
  const std::vector<ClassRule>& classes() const { return classes_; }
  const std::vector<PredicateRule>& predicates() const { return predicates_; }

  // Bit mask of `class_iri` and all its superclasses (0 if unknown).
  uint64_t ClassMask(std::string_view class_iri) const;
  // Mask of all exclusive classes.
  uint64_t exclusive_mask() const { return exclusive_mask_; }
  // Class IRIs whose bits are set in `mask`, in declaration order.
  std::vector<std::string> ClassesIn(uint64_t mask) const;

  // The declared name closest to `iri` (edit distance on local names), for "did you mean".
  std::optional<std::string> Suggest(std::string_view iri) const;

 private:
  std::vector<ClassRule> classes_;
  std::vector<PredicateRule> predicates_;
  std::vector<std::string> datatypes_;
  std::map<std::string, size_t, std::less<>> class_index_, predicate_index_;
  std::vector<uint64_t> closure_;  // per class: mask with superclasses
  uint64_t exclusive_mask_ = 0;
};

}  // namespace cage::kg
