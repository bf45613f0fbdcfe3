#include "cage/kg/vocabulary.h"

#include <algorithm>
#include <cctype>
#include <optional>
#include <vector>

namespace cage::kg::vocab {

std::string Iri(std::string_view local_name) {
  std::string iri(kNamespace);
  iri += local_name;
  return iri;
}

Term Node(std::string_view local_name) { return Term::Iri(Iri(local_name)); }

Term Type() { return Term::Iri(std::string(kRdfType)); }

size_t NameDistance(std::string_view a, std::string_view b) {
  auto sub = [](char x, char y) -> size_t {
    if (x == y) return 0;
    auto alike = [](char c) {
      return c == 'l' || c == '1' || c == 'I' ? 'l'
             : c == 'O' || c == 'o' || c == '0' ? 'o'
                                                : static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    };
    return alike(x) == alike(y) ? 1 : 2;
  };
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = 2 * j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = 2 * i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 2, row[j - 1] + 2, diag + sub(a[i - 1], b[j - 1])});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string_view LocalName(std::string_view term) {
  if (term.substr(0, kPrefix.size() + 1) == "cage:") return term.substr(kPrefix.size() + 1);
  if (term.substr(0, kNamespace.size()) == kNamespace) return term.substr(kNamespace.size());
  if (term.size() > kNamespace.size() + 2 && term.front() == '<' && term.back() == '>' &&
      term.substr(1, kNamespace.size()) == kNamespace)
    return term.substr(1 + kNamespace.size(), term.size() - kNamespace.size() - 2);
  return term;
}

std::string IriFromText(std::string_view text) {
  if (text.size() >= 2 && text.front() == '<' && text.back() == '>') return std::string(text.substr(1, text.size() - 2));
  if (text.find(':') != std::string_view::npos) return Expand(text);
  return Iri(text);
}

Term NodeFromText(std::string_view text) { return Term::Iri(IriFromText(text)); }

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
