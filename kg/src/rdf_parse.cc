// serd reader glue. serd hands statements over without a position, so the input is fed one
// byte at a time (page size 1) and newlines are counted as they are consumed: the line of a
// statement is the line where its last token ended.
#include <serd/serd.h>

#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "rdf_parse_internal.h"

namespace cage::kg::internal {
namespace {

struct ReadState {
  std::string_view text;
  size_t pos = 0;
  int line = 1;
  std::string source;
  SerdEnv* env = nullptr;
  std::vector<RawStatement>* out = nullptr;
  std::string error;  // first error, already formatted
};

size_t ReadBytes(void* buf, size_t size, size_t nmemb, void* stream) {
  auto* st = static_cast<ReadState*>(stream);
  size_t want = size * nmemb;
  size_t n = std::min(want, st->text.size() - st->pos);
  std::memcpy(buf, st->text.data() + st->pos, n);
  for (size_t i = 0; i < n; ++i)
    if (st->text[st->pos + i] == '\n') ++st->line;
  st->pos += n;
  return n;
}

int StreamError(void*) { return 0; }

SerdStatus OnError(void* handle, const SerdError* e) {
  auto* st = static_cast<ReadState*>(handle);
  if (!st->error.empty()) return SERD_SUCCESS;
  char msg[512];
  va_list args;
  va_copy(args, *e->args);
  std::vsnprintf(msg, sizeof msg, e->fmt, args);
  va_end(args);
  std::string m(msg);
  while (!m.empty() && (m.back() == '\n' || m.back() == ' ')) m.pop_back();
  st->error = st->source + ":" + std::to_string(e->line) + ":" + std::to_string(e->col) + ": " + m;
  return SERD_SUCCESS;
}

SerdStatus OnBase(void* handle, const SerdNode* uri) {
  return serd_env_set_base_uri(static_cast<ReadState*>(handle)->env, uri);
}

SerdStatus OnPrefix(void* handle, const SerdNode* name, const SerdNode* uri) {
  return serd_env_set_prefix(static_cast<ReadState*>(handle)->env, name, uri);
}

// Expands a URI/CURIE node to an absolute IRI; false if it cannot be expanded.
bool ExpandIri(ReadState* st, const SerdNode* node, std::string* iri) {
  SerdNode full = serd_env_expand_node(st->env, node);
  if (!full.buf) {
    if (node->type == SERD_URI) {  // already absolute or no base: take it as written
      *iri = std::string(reinterpret_cast<const char*>(node->buf), node->n_bytes);
      return true;
    }
    return false;
  }
  *iri = std::string(reinterpret_cast<const char*>(full.buf), full.n_bytes);
  serd_node_free(&full);
  return true;
}

bool Convert(ReadState* st, const SerdNode* node, const SerdNode* datatype, const char* role, RawNode* out) {
  const std::string lex(reinterpret_cast<const char*>(node->buf), node->n_bytes);
  const std::string where = st->source + ":" + std::to_string(st->line) + ": ";
  switch (node->type) {
    case SERD_BLANK:
      st->error = where + "blank node _:" + lex + " as " + role +
                  " (the CAGE graph is blank-node-free: name every node with an IRI)";
      return false;
    case SERD_URI:
    case SERD_CURIE:
      if (!ExpandIri(st, node, &out->text)) {
        st->error = where + "undefined prefix in '" + lex + "'";
        return false;
      }
      // Found by fuzz_rdf: a relative IRI ("http3sd//x") was stored but could not be written
      // back (export failed). A node of the graph is an absolute IRI (scheme ':' ...).
      if (!serd_uri_string_has_scheme(reinterpret_cast<const uint8_t*>(out->text.c_str()))) {
        st->error = where + "<" + out->text + "> as " + role + " is not an absolute IRI (it needs a scheme such as https:)";
        return false;
      }
      return true;
    case SERD_LITERAL:
      out->is_literal = true;
      out->text = lex;
      if (datatype && !ExpandIri(st, datatype, &out->datatype)) {
        st->error = where + "undefined prefix in datatype of \"" + lex + "\"";
        return false;
      }
      return true;
    default:
      st->error = where + "unsupported node '" + lex + "'";
      return false;
  }
}

SerdStatus OnStatement(void* handle, SerdStatementFlags, const SerdNode*, const SerdNode* s,
                       const SerdNode* p, const SerdNode* o, const SerdNode* datatype, const SerdNode*) {
  auto* st = static_cast<ReadState*>(handle);
  RawStatement raw;
  raw.line = st->line;
  if (!Convert(st, s, nullptr, "subject", &raw.s) || !Convert(st, p, nullptr, "predicate", &raw.p) ||
      !Convert(st, o, datatype, "object", &raw.o))
    return SERD_ERR_BAD_SYNTAX;
  st->out->push_back(std::move(raw));
  return SERD_SUCCESS;
}

}  // namespace

Status ParseRdfText(std::string_view text, RdfFormat format, const std::string& source_name,
                    std::vector<RawStatement>* out) {
  ReadState st;
  st.text = text;
  st.source = source_name;
  st.out = out;
  st.env = serd_env_new(nullptr);
  SerdReader* reader = serd_reader_new(format == RdfFormat::kTurtle ? SERD_TURTLE : SERD_NTRIPLES, &st,
                                       nullptr, OnBase, OnPrefix, OnStatement, nullptr);
  serd_reader_set_error_sink(reader, OnError, &st);
  SerdStatus status = serd_reader_read_source(reader, ReadBytes, StreamError, &st,
                                              reinterpret_cast<const uint8_t*>(source_name.c_str()), 1);
  serd_reader_free(reader);
  serd_env_free(st.env);
  if (!st.error.empty()) return ParseError(st.error);
  if (status > SERD_FAILURE)
    return ParseError(source_name + ":" + std::to_string(st.line) + ": " +
                      reinterpret_cast<const char*>(serd_strerror(status)));
  return Status::Ok();
}

StatusOr<Term> ToTerm(const RawNode& n, const std::string& where) {
  if (!n.is_literal) return Term::Iri(n.text);
  auto t = Term::FromLiteral(n.text, n.datatype);
  if (!t.ok()) return ParseError(where + ": " + t.status().message());
  return t;
}

std::vector<Statement> ParseEmbeddedVocabulary(std::string_view text, const std::string& file_name,
                                               const Provenance& provenance) {
  std::vector<RawStatement> raw;
  const Status parsed = ParseRdfText(text, RdfFormat::kTurtle, file_name, &raw);
  if (!parsed.ok()) {
    std::fprintf(stderr, "cage: the embedded kg/vocab/%s does not parse: %s\n", file_name.c_str(), parsed.message().c_str());
    std::abort();
  }
  std::vector<Statement> out;
  out.reserve(raw.size());
  auto term = [&](const RawNode& n) -> Term {
    auto t = ToTerm(n, file_name);
    if (!t.ok()) {
      std::fprintf(stderr, "cage: bad literal in the embedded kg/vocab/%s: %s\n", file_name.c_str(), t.status().message().c_str());
      std::abort();
    }
    return *t;
  };
  for (const auto& st : raw) out.push_back({term(st.s), term(st.p), term(st.o), provenance});
  return out;
}

}  // namespace cage::kg::internal
