// RDF import/export with serd. Import converts every statement to Terms first (so a bad literal
// anywhere aborts before the store is touched), then applies one Batch whose source locations
// are "file:line", so a schema violation names the line it came from.
#include "cage/kg/rdf_io.h"

#include <serd/serd.h>

#include <fstream>
#include <sstream>

#include "cage/kg/input.h"
#include "cage/kg/vocabulary.h"
#include "rdf_parse_internal.h"

namespace cage::kg {
namespace {

std::string BaseName(const std::string& path) {
  size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

size_t StringSink(const void* buf, size_t len, void* stream) {
  static_cast<std::string*>(stream)->append(static_cast<const char*>(buf), len);
  return len;
}

SerdNode UriNode(const std::string& s) { return serd_node_from_string(SERD_URI, reinterpret_cast<const uint8_t*>(s.c_str())); }

}  // namespace

StatusOr<RdfFormat> RdfFormatFromPath(std::string_view path) {
  auto ends = [&](std::string_view ext) { return path.size() >= ext.size() && path.substr(path.size() - ext.size()) == ext; };
  if (ends(".nt")) return RdfFormat::kNTriples;
  if (ends(".ttl")) return RdfFormat::kTurtle;
  return InvalidArgumentError("cannot tell the RDF format of '" + std::string(path) +
                              "': use a .nt (N-Triples) or .ttl (Turtle) file name");
}

StatusOr<RdfImportSummary> ImportRdfString(TripleStore& store, std::string_view text, RdfFormat format,
                                           const std::string& source_name, Provenance provenance) {
  std::vector<internal::RawStatement> raw;
  CAGE_RETURN_IF_ERROR(internal::ParseRdfText(text, format, source_name, &raw));
  if (provenance.source.empty()) provenance.source = source_name;
  Batch batch;
  for (const auto& st : raw) {
    const std::string where = source_name + ":" + std::to_string(st.line);
    CAGE_ASSIGN_OR_RETURN(Term s, internal::ToTerm(st.s, where));
    CAGE_ASSIGN_OR_RETURN(Term p, internal::ToTerm(st.p, where));
    CAGE_ASSIGN_OR_RETURN(Term o, internal::ToTerm(st.o, where));
    batch.Add(std::move(s), std::move(p), std::move(o), provenance, {source_name, st.line});
  }
  ApplySummary applied;
  CAGE_RETURN_IF_ERROR(store.Apply(batch, &applied));
  RdfImportSummary summary;
  summary.triples_read = raw.size();
  summary.added = applied.added;
  summary.unchanged = applied.unchanged;
  return summary;
}

StatusOr<RdfImportSummary> ImportRdfFile(TripleStore& store, const std::string& path, std::optional<RdfFormat> format,
                                         Provenance provenance) {
  if (!format) {
    CAGE_ASSIGN_OR_RETURN(RdfFormat f, RdfFormatFromPath(path));
    format = f;
  }
  CAGE_ASSIGN_OR_RETURN(const std::string text, ReadInputFile(path, InputKind::kGraph));
  if (provenance.source.empty()) provenance.source = "rdf:" + BaseName(path);
  return ImportRdfString(store, text, *format, BaseName(path), std::move(provenance));
}

StatusOr<std::string> ExportRdfString(const TripleStore& store, RdfFormat format) {
  std::string out;
  SerdEnv* env = serd_env_new(nullptr);
  const std::pair<const char*, std::string> prefixes[] = {
      {"cage", std::string(vocab::kNamespace)},
      {"rdf", "http://www.w3.org/1999/02/22-rdf-syntax-ns#"},
      {"rdfs", "http://www.w3.org/2000/01/rdf-schema#"},
      {"xsd", std::string(vocab::kXsd)}};
  for (const auto& [name, uri] : prefixes)
    serd_env_set_prefix_from_strings(env, reinterpret_cast<const uint8_t*>(name),
                                     reinterpret_cast<const uint8_t*>(uri.c_str()));
  const bool turtle = format == RdfFormat::kTurtle;
  SerdWriter* writer = serd_writer_new(turtle ? SERD_TURTLE : SERD_NTRIPLES,
                                       static_cast<SerdStyle>(turtle ? (SERD_STYLE_ABBREVIATED | SERD_STYLE_CURIED) : 0),
                                       env, nullptr, StringSink, &out);
  if (turtle) serd_env_foreach(env, reinterpret_cast<SerdPrefixSink>(serd_writer_set_prefix), writer);
  SerdStatus status = SERD_SUCCESS;
  store.Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
    const Term& s = store.term(t.s);
    const Term& p = store.term(t.p);
    const Term& o = store.term(t.o);
    SerdNode sn = UriNode(s.text());
    SerdNode pn = UriNode(p.text());
    std::string lex, datatype;
    SerdNode on, dn = SERD_NODE_NULL;
    if (o.is_iri()) {
      on = UriNode(o.text());
    } else {
      lex = o.Lexical();
      if (o.kind() == TermKind::kDouble && lex.find_first_of(".eEn") == std::string::npos) lex += ".0";
      if (lex == "inf") lex = "INF";
      else if (lex == "-inf") lex = "-INF";
      else if (lex == "nan" || lex == "-nan") lex = "NaN";
      on = serd_node_from_string(SERD_LITERAL, reinterpret_cast<const uint8_t*>(lex.c_str()));
      if (o.kind() != TermKind::kString) {
        datatype = o.DatatypeIri();
        dn = UriNode(datatype);
      }
    }
    status = serd_writer_write_statement(writer, 0, nullptr, &sn, &pn, &on, dn.buf ? &dn : nullptr, nullptr);
    return status == SERD_SUCCESS;
  });
  serd_writer_finish(writer);
  serd_writer_free(writer);
  serd_env_free(env);
  if (status != SERD_SUCCESS)
    return InternalError(std::string("serd could not write a statement: ") +
                         reinterpret_cast<const char*>(serd_strerror(status)));
  return out;
}

Status ExportRdfFile(const TripleStore& store, const std::string& path, RdfFormat format) {
  CAGE_ASSIGN_OR_RETURN(std::string text, ExportRdfString(store, format));
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return IoError("cannot write " + path);
  out << text;
  out.close();
  if (!out) return IoError("failed writing " + path);
  return Status::Ok();
}

}  // namespace cage::kg
