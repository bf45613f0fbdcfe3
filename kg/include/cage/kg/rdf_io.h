// RDF interchange for the CAGE graph (serd): import and export N-Triples and Turtle.
//
// Import parses the whole document first, then applies it as ONE batch (schema-validated):
// a syntax error or a schema violation anywhere means nothing is imported, and the Status
// names "file:line: reason". Blank nodes are rejected (the graph is blank-node-free).
// Export writes every triple with the cage:, rdf:, rdfs: and xsd: prefixes (Turtle) so other
// RDF tools (rdflib, serdi) read it back with the same triple count.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

enum class RdfFormat { kNTriples, kTurtle };

// From a file extension: .nt -> N-Triples, .ttl -> Turtle; InvalidArgument otherwise.
StatusOr<RdfFormat> RdfFormatFromPath(std::string_view path);

struct RdfImportSummary {
  size_t triples_read = 0;
  size_t added = 0;
  size_t unchanged = 0;
};

// Imports a file; the format defaults to the one its extension names. Every triple gets
// `provenance` (its source defaults to the file name).
StatusOr<RdfImportSummary> ImportRdfFile(TripleStore& store, const std::string& path,
                                         std::optional<RdfFormat> format = std::nullopt,
                                         Provenance provenance = {});
// Imports text; `source_name` is used in error messages ("starter.ttl:12: ...").
StatusOr<RdfImportSummary> ImportRdfString(TripleStore& store, std::string_view text, RdfFormat format,
                                           const std::string& source_name, Provenance provenance = {});

Status ExportRdfFile(const TripleStore& store, const std::string& path, RdfFormat format);
StatusOr<std::string> ExportRdfString(const TripleStore& store, RdfFormat format);

}  // namespace cage::kg
