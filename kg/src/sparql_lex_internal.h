// The SPARQL tokenizer (sparql_lex.cc) and the position helper the parser's errors use.
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::kg::sparql_internal {

enum class Tok : uint8_t {
  kEnd,
  kIri,      // <...>: text is the IRI
  kPname,    // prefix:local: text is "prefix:local" as written
  kVar,      // ?x or $x: text is "x"
  kString,   // text is the unescaped value
  kLangTag,  // @en: text is "en"
  kInteger, kDecimal, kDouble,  // text is the lexical form
  kWord,     // a keyword, a function name, 'a', true, false: text as written
  kPunct,    // { } ( ) [ ] . , ; * = != < > <= >= ! && || + - / ^^ ^ | ?
};

struct Token {
  Tok kind = Tok::kEnd;
  std::string text;
  size_t offset = 0;  // byte offset in the query text
};

// "line 2, column 7" (both 1-based; columns count characters, not bytes).
std::string Where(std::string_view text, size_t offset);

// The whole text as tokens, ending with kEnd. kInvalidArgument (with the position) for text
// that is not UTF-8, holds a NUL, or has a malformed token (an unterminated string or IRI, a
// bad escape, a stray character).
StatusOr<std::vector<Token>> Tokenize(std::string_view text);

// ASCII upper case (keywords and function names are case-insensitive).
std::string Upper(std::string_view s);
// The built-in functions the parser accepts: upper-case name -> (fewest, most) arguments.
const std::map<std::string, std::pair<int, int>>& Builtins();
// COUNT SUM MIN MAX SAMPLE AVG GROUP_CONCAT (the last two are parsed to be refused by name).
bool IsAggregateName(const std::string& upper_name);

}  // namespace cage::kg::sparql_internal
