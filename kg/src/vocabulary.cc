#include "cage/kg/vocabulary.h"

#include <optional>

namespace cage::kg::vocab {

std::string Iri(std::string_view local_name) {
  std::string iri(kNamespace);
  iri += local_name;
  return iri;
}

Term Node(std::string_view local_name) { return Term::Iri(Iri(local_name)); }

Term Type() { return Term::Iri(std::string(kRdfType)); }

std::string Expand(std::string_view t) {
  if (t.size() >= 2 && t.front() == '<' && t.back() == '>') return std::string(t.substr(1, t.size() - 2));
  auto with = [&](std::string_view prefix, std::string_view ns) -> std::optional<std::string> {
    if (t.substr(0, prefix.size()) == prefix) return std::string(ns) + std::string(t.substr(prefix.size()));
    return std::nullopt;
  };
  if (t == "a") return std::string(kRdfType);
  if (auto s = with("cage:", kNamespace)) return *s;
  if (auto s = with("rdf:", "http://www.w3.org/1999/02/22-rdf-syntax-ns#")) return *s;
  if (auto s = with("rdfs:", "http://www.w3.org/2000/01/rdf-schema#")) return *s;
  if (auto s = with("xsd:", kXsd)) return *s;
  return std::string(t);
}

}  // namespace cage::kg::vocab
