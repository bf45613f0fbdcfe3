// Internal: serd-based parsing of N-Triples / Turtle into raw statements with line numbers.
// Used by the schema loader (cage.ttl) and by ImportRdf*. Not part of the public API.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/rdf_io.h"
#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg::internal {

// One node as read: an absolute IRI, or a literal with its (absolute) datatype IRI ("" for a
// plain or language-tagged string).
struct RawNode {
  bool is_literal = false;
  std::string text;      // IRI or lexical form
  std::string datatype;  // literals only
};

struct RawStatement {
  RawNode s, p, o;
  int line = 0;  // 1-based line where the statement ended
};

// The Term a raw node stands for; a malformed literal is ParseError("where: reason").
StatusOr<Term> ToTerm(const RawNode& n, const std::string& where);

// Parses `text`; errors are ParseError("source:line:col: reason"). Blank nodes are rejected.
Status ParseRdfText(std::string_view text, RdfFormat format, const std::string& source_name,
                    std::vector<RawStatement>* out);

// The statements of a Turtle vocabulary embedded in the library (kg/CMakeLists.txt
// cage_embed_text: affordances.ttl, classes.ttl), each with `provenance`. The file is part of the
// build, so one that does not parse is a programmer error: aborts with a message naming it.
std::vector<Statement> ParseEmbeddedVocabulary(std::string_view text, const std::string& file_name,
                                               const Provenance& provenance);

}  // namespace cage::kg::internal
