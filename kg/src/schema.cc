#include "cage/kg/schema.h"

#include <algorithm>
#include <charconv>
#include <set>
#include <unordered_map>

#include "cage/kg/vocabulary.h"
#include "rdf_parse_internal.h"

namespace cage::kg {
namespace internal {
extern const char kCageTtl[];  // generated from kg/vocab/cage.ttl (kg/CMakeLists.txt)
}  // namespace internal

namespace {

constexpr std::string_view kRdfs = "http://www.w3.org/2000/01/rdf-schema#";
constexpr std::string_view kRdf = "http://www.w3.org/1999/02/22-rdf-syntax-ns#";

std::string Rdfs(std::string_view local) { return std::string(kRdfs) + std::string(local); }
std::string Rdf(std::string_view local) { return std::string(kRdf) + std::string(local); }
std::string Xsd(std::string_view local) { return std::string(vocab::kXsd) + std::string(local); }

const std::set<std::string>& AnnotationIris() {
  static const std::set<std::string> kIris = {
      vocab::Iri("exclusive"), vocab::Iri("maxCardinality"), vocab::Iri("minCardinality"),
      vocab::Iri("minValue"),  vocab::Iri("maxValue"),       vocab::Iri("vectorLength")};
  return kIris;
}

std::string Compact(std::string_view iri) { return Term::Iri(std::string(iri)).ToCompact(); }

}  // namespace

std::string_view Schema::BuiltinTurtle() { return internal::kCageTtl; }

const Schema& Schema::Builtin() {
  static const Schema* schema = [] {
    auto parsed = FromTurtle(BuiltinTurtle(), "cage.ttl");
    if (!parsed.ok()) std::abort();  // the shipped vocabulary is broken: a build bug (tested)
    return new Schema(std::move(parsed).value());
  }();
  return *schema;
}

StatusOr<Schema> Schema::FromTurtle(std::string_view text, const std::string& source_name) {
  std::vector<internal::RawStatement> raw;
  CAGE_RETURN_IF_ERROR(internal::ParseRdfText(text, RdfFormat::kTurtle, source_name, &raw));

  const std::string type = Rdf("type");
  std::vector<std::string> class_order, predicate_order;
  std::set<std::string> datatypes;
  std::unordered_map<std::string, std::vector<const internal::RawStatement*>> about;
  for (const auto& st : raw) {
    about[st.s.text].push_back(&st);
    if (st.p.text != type || st.o.is_literal) continue;
    if (st.o.text == Rdfs("Class")) class_order.push_back(st.s.text);
    else if (st.o.text == Rdf("Property") && !AnnotationIris().count(st.s.text)) predicate_order.push_back(st.s.text);
    else if (st.o.text == Rdfs("Datatype")) datatypes.insert(st.s.text);
  }

  Schema schema;
  schema.datatypes_.assign(datatypes.begin(), datatypes.end());
  if (class_order.size() > 64) return ParseError(source_name + ": more than 64 classes");
  for (const std::string& iri : class_order) {
    ClassRule rule;
    rule.iri = iri;
    rule.bit = static_cast<int>(schema.classes_.size());
    for (const auto* st : about[iri]) {
      if (st->p.text == vocab::Iri("exclusive")) rule.exclusive = st->o.text == "true" || st->o.text == "1";
      else if (st->p.text == Rdfs("subClassOf")) rule.superclasses.push_back(st->o.text);
      else if (st->p.text == Rdfs("comment")) rule.comment = st->o.text;
    }
    schema.class_index_[iri] = schema.classes_.size();
    schema.classes_.push_back(std::move(rule));
  }
  for (const ClassRule& c : schema.classes_)
    for (const std::string& super : c.superclasses)
      if (!schema.class_index_.count(super))
        return ParseError(source_name + ": class " + Compact(c.iri) + " has undeclared superclass " + Compact(super));

  // Transitive closure of subClassOf as bit masks.
  schema.closure_.assign(schema.classes_.size(), 0);
  for (size_t i = 0; i < schema.classes_.size(); ++i) {
    std::vector<size_t> todo{i};
    uint64_t mask = 0;
    while (!todo.empty()) {
      size_t c = todo.back();
      todo.pop_back();
      if (mask & (uint64_t{1} << c)) continue;
      mask |= uint64_t{1} << c;
      for (const std::string& super : schema.classes_[c].superclasses) todo.push_back(schema.class_index_[super]);
    }
    schema.closure_[i] = mask;
    if (schema.classes_[i].exclusive) schema.exclusive_mask_ |= uint64_t{1} << i;
  }

  auto number = [&](const internal::RawStatement* st, double* out) -> Status {
    const std::string& lex = st->o.text;
    auto [ptr, ec] = std::from_chars(lex.data(), lex.data() + lex.size(), *out);
    if (!st->o.is_literal || ec != std::errc() || ptr != lex.data() + lex.size())
      return ParseError(source_name + ":" + std::to_string(st->line) + ": " + Compact(st->p.text) +
                        " needs a number, got '" + lex + "'");
    return Status::Ok();
  };

  for (const std::string& iri : predicate_order) {
    PredicateRule rule;
    rule.iri = iri;
    for (const auto* st : about[iri]) {
      const std::string where = source_name + ":" + std::to_string(st->line) + ": ";
      const std::string& p = st->p.text;
      double v = 0;
      if (p == Rdfs("domain")) {
        if (!schema.class_index_.count(st->o.text))
          return ParseError(where + "domain of " + Compact(iri) + " is not a declared class: " + Compact(st->o.text));
        rule.domain = st->o.text;
      } else if (p == Rdfs("range")) {
        rule.range = st->o.text;
        if (schema.class_index_.count(st->o.text)) {
          rule.range_kind = PredicateRule::Range::kClass;
        } else {
          rule.range_kind = PredicateRule::Range::kLiteral;
          if (st->o.text == Xsd("integer")) rule.literal_kind = TermKind::kInteger;
          else if (st->o.text == Xsd("double")) rule.literal_kind = TermKind::kDouble;
          else if (st->o.text == Xsd("string")) rule.literal_kind = TermKind::kString;
          else if (st->o.text == vocab::Iri("floatVector")) rule.literal_kind = TermKind::kFloatVector;
          else return ParseError(where + "range of " + Compact(iri) + " is neither a declared class nor a supported datatype: " + Compact(st->o.text));
        }
      } else if (p == vocab::Iri("maxCardinality")) {
        CAGE_RETURN_IF_ERROR(number(st, &v));
        rule.max_cardinality = static_cast<int>(v);
      } else if (p == vocab::Iri("minCardinality")) {
        CAGE_RETURN_IF_ERROR(number(st, &v));
        rule.min_cardinality = static_cast<int>(v);
      } else if (p == vocab::Iri("minValue")) {
        CAGE_RETURN_IF_ERROR(number(st, &v));
        rule.min_value = v;
      } else if (p == vocab::Iri("maxValue")) {
        CAGE_RETURN_IF_ERROR(number(st, &v));
        rule.max_value = v;
      } else if (p == vocab::Iri("vectorLength")) {
        CAGE_RETURN_IF_ERROR(number(st, &v));
        rule.vector_length = static_cast<size_t>(v);
      } else if (p == Rdfs("comment")) {
        rule.comment = st->o.text;
      }
    }
    if (rule.min_cardinality && !rule.domain)
      return ParseError(source_name + ": " + Compact(iri) + " has cage:minCardinality but no rdfs:domain");
    schema.predicate_index_[iri] = schema.predicates_.size();
    schema.predicates_.push_back(std::move(rule));
  }
  return schema;
}

const Schema::ClassRule* Schema::class_rule(std::string_view iri) const {
  auto it = class_index_.find(iri);
  return it == class_index_.end() ? nullptr : &classes_[it->second];
}

const Schema::PredicateRule* Schema::predicate(std::string_view iri) const {
  auto it = predicate_index_.find(iri);
  return it == predicate_index_.end() ? nullptr : &predicates_[it->second];
}

bool Schema::IsAnnotation(std::string_view iri) const { return AnnotationIris().count(std::string(iri)) > 0; }

bool Schema::IsDeclared(std::string_view iri) const {
  return class_rule(iri) || predicate(iri) || IsAnnotation(iri) ||
         std::find(datatypes_.begin(), datatypes_.end(), iri) != datatypes_.end();
}

uint64_t Schema::ClassMask(std::string_view class_iri) const {
  auto it = class_index_.find(class_iri);
  return it == class_index_.end() ? 0 : closure_[it->second];
}

std::vector<std::string> Schema::ClassesIn(uint64_t mask) const {
  std::vector<std::string> out;
  for (const ClassRule& c : classes_)
    if (mask & (uint64_t{1} << c.bit)) out.push_back(c.iri);
  return out;
}

std::optional<std::string> Schema::Suggest(std::string_view iri) const {
  std::string_view local = iri;
  if (local.rfind(vocab::kNamespace, 0) == 0) local.remove_prefix(vocab::kNamespace.size());
  std::optional<std::string> best;
  size_t best_d = 2 * (std::max<size_t>(2, local.size() / 3) + 1);  // half steps (vocab::NameDistance)
  auto consider = [&](const std::string& candidate) {
    std::string_view cl = candidate;
    if (cl.rfind(vocab::kNamespace, 0) != 0) return;
    cl.remove_prefix(vocab::kNamespace.size());
    size_t d = vocab::NameDistance(local, cl);
    if (d < best_d) { best_d = d; best = candidate; }
  };
  for (const auto& c : classes_) consider(c.iri);
  for (const auto& p : predicates_) consider(p.iri);
  return best;
}

}  // namespace cage::kg
