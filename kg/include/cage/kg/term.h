// cage::kg::Term — an RDF term of the CAGE graph: an IRI or a typed literal.
//
// The graph is blank-node-free. Literals are strings (xsd:string), integers (xsd:integer),
// doubles (xsd:double) and compact float vectors (cage:floatVector, lexical form: decimal
// numbers separated by single spaces) for dense descriptors such as the 640-bin ESF.
//
//   Term t = Term::Iri(vocab::Iri("hasPart"));
//   Term v = Term::FloatVector({0.1f, 0.2f});
//   t.ToNTriples();   // "<https://w3id.org/cage/ns#hasPart>"
//   t.ToCompact();    // "cage:hasPart"
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::kg {

enum class TermKind : uint8_t {
  kIri = 0,
  kString = 1,
  kInteger = 2,
  kDouble = 3,
  kFloatVector = 4,
};

const char* TermKindName(TermKind kind);  // "iri", "string", "integer", "double", "float_vector"

class Term {
 public:
  Term() = default;  // the empty IRI; only useful as a placeholder

  static Term Iri(std::string iri);
  static Term String(std::string value);
  static Term Integer(int64_t value);
  static Term Double(double value);
  static Term FloatVector(std::vector<float> values);

  // Builds a literal from its lexical form and datatype IRI (xsd:string, xsd:integer,
  // xsd:int, xsd:long, xsd:double, xsd:decimal, xsd:float, cage:floatVector).
  static StatusOr<Term> FromLiteral(std::string_view lexical, std::string_view datatype_iri);

  TermKind kind() const { return kind_; }
  bool is_iri() const { return kind_ == TermKind::kIri; }
  bool is_literal() const { return kind_ != TermKind::kIri; }

  // The IRI (kIri) or the string value (kString). Empty for other kinds.
  const std::string& text() const { return text_; }
  int64_t integer() const { return integer_; }
  double real() const { return real_; }  // kDouble; kInteger converted
  const std::vector<float>& vector() const { return vector_; }

  // Lexical form without quotes or datatype: the IRI, the string, "42", "0.5", "0.1 0.2".
  std::string Lexical() const;
  // Datatype IRI of a literal (xsd:... or cage:floatVector); empty for IRIs.
  std::string DatatypeIri() const;
  // N-Triples form: <iri>, "escaped"  or "lex"^^<datatype>.
  std::string ToNTriples() const;
  // Short human form: cage:hasPart for IRIs in the cage namespace, <iri> otherwise,
  // "text" for strings, 42, 0.5, and vec[640] for float vectors.
  std::string ToCompact() const;
  // The local name of an IRI in the cage namespace ("hasPart"), otherwise ToCompact().
  std::string LocalName() const;

  // Canonical identity key (kind byte + lexical), used for dictionary encoding.
  std::string Key() const;

  friend bool operator==(const Term& a, const Term& b) { return a.kind_ == b.kind_ && a.Key() == b.Key(); }
  friend bool operator!=(const Term& a, const Term& b) { return !(a == b); }

 private:
  TermKind kind_ = TermKind::kIri;
  std::string text_;
  int64_t integer_ = 0;
  double real_ = 0.0;
  std::vector<float> vector_;
};

}  // namespace cage::kg

template <>
struct std::hash<cage::kg::Term> {
  size_t operator()(const cage::kg::Term& t) const { return std::hash<std::string>()(t.Key()); }
};
