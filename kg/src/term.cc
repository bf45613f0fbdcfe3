#include "cage/kg/term.h"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

constexpr std::string_view kXsdString = "http://www.w3.org/2001/XMLSchema#string";
constexpr std::string_view kXsdInteger = "http://www.w3.org/2001/XMLSchema#integer";
constexpr std::string_view kXsdDouble = "http://www.w3.org/2001/XMLSchema#double";

// Shortest text that reads back to the same value.
std::string FormatDouble(double v) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, end);
}

std::string FormatFloat(float v) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, end);
}

std::string EscapeNTriplesString(const std::string& s) {
  std::string out;
  out.reserve(s.size() + 2);
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default: out += c;
    }
  }
  return out;
}

bool EndsWithLocal(std::string_view iri, std::string_view local) {
  return iri.size() > local.size() && iri.substr(iri.size() - local.size()) == local &&
         (iri[iri.size() - local.size() - 1] == '#' || iri[iri.size() - local.size() - 1] == '/');
}

}  // namespace

const char* TermKindName(TermKind kind) {
  switch (kind) {
    case TermKind::kIri: return "iri";
    case TermKind::kString: return "string";
    case TermKind::kInteger: return "integer";
    case TermKind::kDouble: return "double";
    case TermKind::kFloatVector: return "float_vector";
  }
  return "unknown";
}

Term Term::Iri(std::string iri) {
  Term t;
  t.kind_ = TermKind::kIri;
  t.text_ = std::move(iri);
  return t;
}

Term Term::String(std::string value) {
  Term t;
  t.kind_ = TermKind::kString;
  t.text_ = std::move(value);
  return t;
}

Term Term::Integer(int64_t value) {
  Term t;
  t.kind_ = TermKind::kInteger;
  t.integer_ = value;
  t.real_ = static_cast<double>(value);
  return t;
}

Term Term::Double(double value) {
  Term t;
  t.kind_ = TermKind::kDouble;
  t.real_ = value;
  return t;
}

Term Term::FloatVector(std::vector<float> values) {
  Term t;
  t.kind_ = TermKind::kFloatVector;
  t.vector_ = std::move(values);
  return t;
}

StatusOr<Term> Term::FromLiteral(std::string_view lexical, std::string_view datatype) {
  const std::string lex(lexical);
  if (datatype.empty() || datatype == kXsdString) return String(lex);
  if (EndsWithLocal(datatype, "integer") || EndsWithLocal(datatype, "int") ||
      EndsWithLocal(datatype, "long") || EndsWithLocal(datatype, "short")) {
    int64_t v = 0;
    auto [ptr, ec] = std::from_chars(lex.data(), lex.data() + lex.size(), v);
    if (ec != std::errc() || ptr != lex.data() + lex.size() || lex.empty())
      return ParseError("'" + lex + "' is not an integer");
    return Integer(v);
  }
  if (EndsWithLocal(datatype, "double") || EndsWithLocal(datatype, "decimal") ||
      EndsWithLocal(datatype, "float")) {
    double v = 0;
    auto [ptr, ec] = std::from_chars(lex.data(), lex.data() + lex.size(), v);
    if (ec != std::errc() || ptr != lex.data() + lex.size() || lex.empty())
      return ParseError("'" + lex + "' is not a number");
    return Double(v);
  }
  if (datatype == vocab::Iri("floatVector")) {
    std::vector<float> values;
    const char* p = lex.data();
    const char* end = lex.data() + lex.size();
    while (p < end) {
      while (p < end && *p == ' ') ++p;
      if (p == end) break;
      float v = 0;
      auto [next, ec] = std::from_chars(p, end, v);
      if (ec != std::errc()) {
        // from_chars rejects "nan"/"inf" spellings on some libraries; accept them explicitly.
        std::string_view rest(p, static_cast<size_t>(end - p));
        if (rest.substr(0, 3) == "nan") { v = NAN; next = p + 3; }
        else return ParseError("float vector element " + std::to_string(values.size()) + " is not a number");
      }
      values.push_back(v);
      p = next;
    }
    return FloatVector(std::move(values));
  }
  return ParseError("unsupported literal datatype <" + std::string(datatype) + ">");
}

std::string Term::Lexical() const {
  switch (kind_) {
    case TermKind::kIri:
    case TermKind::kString: return text_;
    case TermKind::kInteger: return std::to_string(integer_);
    case TermKind::kDouble: return FormatDouble(real_);
    case TermKind::kFloatVector: {
      std::string out;
      out.reserve(vector_.size() * 10);
      for (size_t i = 0; i < vector_.size(); ++i) {
        if (i) out += ' ';
        out += FormatFloat(vector_[i]);
      }
      return out;
    }
  }
  return {};
}

std::string Term::DatatypeIri() const {
  switch (kind_) {
    case TermKind::kIri: return {};
    case TermKind::kString: return std::string(kXsdString);
    case TermKind::kInteger: return std::string(kXsdInteger);
    case TermKind::kDouble: return std::string(kXsdDouble);
    case TermKind::kFloatVector: return vocab::Iri("floatVector");
  }
  return {};
}

namespace {
// `open` + s + `close`, appended piecewise (GCC 12 warns, falsely, -Wrestrict, on "<" + s).
std::string Wrapped(std::string_view open, std::string_view s, std::string_view close) {
  std::string out;
  out.reserve(open.size() + s.size() + close.size());
  out.append(open).append(s).append(close);
  return out;
}
}  // namespace

std::string Term::ToNTriples() const {
  if (kind_ == TermKind::kIri) return Wrapped("<", text_, ">");
  if (kind_ == TermKind::kString) return Wrapped("\"", EscapeNTriplesString(text_), "\"");
  return Wrapped("\"", Lexical(), "\"^^<") + DatatypeIri() + ">";
}

std::string Term::ToCompact() const {
  switch (kind_) {
    case TermKind::kIri: {
      if (text_.rfind(vocab::kNamespace, 0) == 0)
        return std::string(vocab::kPrefix) + ":" + text_.substr(vocab::kNamespace.size());
      if (text_ == vocab::kRdfType) return "rdf:type";
      if (text_.rfind("http://www.w3.org/2000/01/rdf-schema#", 0) == 0) return "rdfs:" + text_.substr(37);
      if (text_.rfind("http://www.w3.org/1999/02/22-rdf-syntax-ns#", 0) == 0) return "rdf:" + text_.substr(43);
      if (text_.rfind(vocab::kXsd, 0) == 0) return "xsd:" + text_.substr(vocab::kXsd.size());
      return Wrapped("<", text_, ">");
    }
    case TermKind::kString: return Wrapped("\"", EscapeNTriplesString(text_), "\"");
    case TermKind::kInteger:
    case TermKind::kDouble: return Lexical();
    case TermKind::kFloatVector: return "vec[" + std::to_string(vector_.size()) + "]";
  }
  return {};
}

std::string Term::LocalName() const {
  if (kind_ == TermKind::kIri && text_.rfind(vocab::kNamespace, 0) == 0)
    return text_.substr(vocab::kNamespace.size());
  return ToCompact();
}

std::string Term::Key() const {
  std::string key(1, static_cast<char>('0' + static_cast<int>(kind_)));
  key += Lexical();
  return key;
}

}  // namespace cage::kg
