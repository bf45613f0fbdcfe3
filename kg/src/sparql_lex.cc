// SPARQL 1.1 tokens (the terminals of the W3C grammar, section 19.8). A '<' starts an IRI only
// when an IRIREF follows (no space, quote or brace before the '>'); otherwise it is the
// comparison, so `?x < 3` and `?x <= ?y` read as expressions.
#include "sparql_lex_internal.h"

#include <cctype>
#include <cstdint>
#include <map>

#include "cage/kg/input.h"
#include "cage/kg/sparql.h"

namespace cage::kg::sparql_internal {
namespace {

bool IsNameStart(unsigned char c) { return std::isalpha(c) || c == '_' || c >= 0x80; }
bool IsNameChar(unsigned char c) { return std::isalnum(c) || c == '_' || c == '-' || c >= 0x80; }

void AppendUtf8(std::string& out, uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (cp >> 18));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

class Lexer {
 public:
  explicit Lexer(std::string_view text) : text_(text) {}

  StatusOr<std::vector<Token>> Run() {
    if (auto bad = FindBadText(text_))
      return Error(bad->offset, std::string("the query contains ") + bad->reason + " (text must be UTF-8 without NUL bytes)");
    std::vector<Token> out;
    while (true) {
      SkipSpace();
      Token t;
      t.offset = pos_;
      if (pos_ >= text_.size()) {
        out.push_back(t);
        return out;
      }
      CAGE_RETURN_IF_ERROR(Next(t));
      out.push_back(std::move(t));
    }
  }

 private:
  Status Error(size_t at, const std::string& message) const {
    return InvalidArgumentError(Where(text_, at) + ": " + message);
  }
  unsigned char At(size_t i) const { return i < text_.size() ? static_cast<unsigned char>(text_[i]) : 0; }
  void SkipSpace() {
    while (pos_ < text_.size()) {
      if (std::isspace(At(pos_))) ++pos_;
      else if (At(pos_) == '#') while (pos_ < text_.size() && At(pos_) != '\n') ++pos_;
      else break;
    }
  }

  Status Next(Token& t) {
    const unsigned char c = At(pos_);
    if (c == '<') {
      size_t end = pos_ + 1;
      while (end < text_.size()) {
        unsigned char d = At(end);
        if (d == '>' || d <= 0x20 || d == '<' || d == '"' || d == '{' || d == '}' || d == '|' || d == '^' ||
            d == '`' || d == '\\')
          break;
        ++end;
      }
      if (At(end) == '>') {
        t.kind = Tok::kIri;
        t.text = std::string(text_.substr(pos_ + 1, end - pos_ - 1));
        pos_ = end + 1;
        return Status::Ok();
      }
      return Punct(t, At(pos_ + 1) == '=' ? 2 : 1);
    }
    if (c == '?' || c == '$') {
      size_t end = pos_ + 1;
      while (end < text_.size() && IsNameChar(At(end)) && At(end) != '-') ++end;
      if (end == pos_ + 1) return Punct(t, 1);  // '?' of a property path
      t.kind = Tok::kVar;
      t.text = std::string(text_.substr(pos_ + 1, end - pos_ - 1));
      pos_ = end;
      return Status::Ok();
    }
    if (c == '"' || c == '\'') return String(t);
    if (c == '@') {
      size_t end = pos_ + 1;
      while (end < text_.size() && (std::isalnum(At(end)) || At(end) == '-')) ++end;
      if (end == pos_ + 1) return Error(pos_, "'@' must be followed by a language tag");
      t.kind = Tok::kLangTag;
      t.text = std::string(text_.substr(pos_ + 1, end - pos_ - 1));
      pos_ = end;
      return Status::Ok();
    }
    if (std::isdigit(c) || (c == '.' && std::isdigit(At(pos_ + 1)))) return Number(t);
    if (IsNameStart(c) || c == ':') return Name(t);
    static constexpr std::string_view kTwo[] = {"!=", "<=", ">=", "&&", "||", "^^"};
    for (std::string_view two : kTwo)
      if (text_.substr(pos_, 2) == two) return Punct(t, 2);
    if (std::string_view("{}()[].,;*=<>!+-/^|").find(static_cast<char>(c)) != std::string_view::npos) return Punct(t, 1);
    return Error(pos_, std::string("unexpected character '") + static_cast<char>(c) + "'");
  }

  Status Punct(Token& t, size_t n) {
    t.kind = Tok::kPunct;
    t.text = std::string(text_.substr(pos_, n));
    pos_ += n;
    return Status::Ok();
  }

  Status Number(Token& t) {
    size_t end = pos_;
    while (std::isdigit(At(end))) ++end;
    t.kind = Tok::kInteger;
    if (At(end) == '.' && std::isdigit(At(end + 1))) {
      t.kind = Tok::kDecimal;
      ++end;
      while (std::isdigit(At(end))) ++end;
    }
    if (At(end) == 'e' || At(end) == 'E') {
      size_t e = end + 1;
      if (At(e) == '+' || At(e) == '-') ++e;
      if (!std::isdigit(At(e))) return Error(pos_, "malformed number: an exponent needs digits");
      while (std::isdigit(At(e))) ++e;
      t.kind = Tok::kDouble;
      end = e;
    }
    t.text = std::string(text_.substr(pos_, end - pos_));
    pos_ = end;
    return Status::Ok();
  }

  // A prefixed name (prefix:local, :local, prefix:) or a word (keyword, function, a, true).
  Status Name(Token& t) {
    size_t end = pos_;
    while (end < text_.size() && (IsNameChar(At(end)) || At(end) == '.')) ++end;
    while (end > pos_ && At(end - 1) == '.') --end;  // a name does not end with '.'
    if (At(end) != ':') {
      t.kind = Tok::kWord;
      t.text = std::string(text_.substr(pos_, end - pos_));
      pos_ = end;
      return Status::Ok();
    }
    size_t local = end + 1;
    while (local < text_.size() && (IsNameChar(At(local)) || At(local) == '.' || At(local) == ':' || At(local) == '%'))
      ++local;
    while (local > end + 1 && At(local - 1) == '.') --local;
    t.kind = Tok::kPname;
    t.text = std::string(text_.substr(pos_, local - pos_));
    pos_ = local;
    return Status::Ok();
  }

  Status String(Token& t) {
    const size_t start = pos_;
    const char quote = static_cast<char>(At(pos_));
    const bool long_form = At(pos_ + 1) == quote && At(pos_ + 2) == quote;
    pos_ += long_form ? 3 : 1;
    std::string value;
    while (true) {
      if (pos_ >= text_.size()) return Error(start, "unterminated string: missing its closing quote");
      const char c = text_[pos_];
      if (long_form) {
        if (c == quote && At(pos_ + 1) == quote && At(pos_ + 2) == quote) { pos_ += 3; break; }
      } else {
        if (c == quote) { ++pos_; break; }
        if (c == '\n' || c == '\r') return Error(start, "unterminated string: a line ends inside it (use \"\"\" for long strings)");
      }
      if (c != '\\') { value += c; ++pos_; continue; }
      const char e = static_cast<char>(At(pos_ + 1));
      const size_t esc = pos_;
      pos_ += 2;
      switch (e) {
        case 't': value += '\t'; break;
        case 'n': value += '\n'; break;
        case 'r': value += '\r'; break;
        case 'b': value += '\b'; break;
        case 'f': value += '\f'; break;
        case '"': value += '"'; break;
        case '\'': value += '\''; break;
        case '\\': value += '\\'; break;
        case 'u':
        case 'U': {
          const size_t n = e == 'u' ? 4 : 8;
          uint32_t cp = 0;
          for (size_t i = 0; i < n; ++i) {
            const unsigned char h = At(pos_ + i);
            if (!std::isxdigit(h)) return Error(esc, std::string("malformed \\") + e + " escape: needs " + std::to_string(n) + " hex digits");
            cp = cp * 16 + static_cast<uint32_t>(std::isdigit(h) ? h - '0' : std::tolower(h) - 'a' + 10);
          }
          if (cp == 0 || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            return Error(esc, "the escape names no character allowed in a string");
          AppendUtf8(value, cp);
          pos_ += n;
          break;
        }
        default:
          return Error(esc, std::string("unknown escape '\\") + e + "' in a string");
      }
    }
    t.kind = Tok::kString;
    t.text = std::move(value);
    return Status::Ok();
  }

  std::string_view text_;
  size_t pos_ = 0;
};

}  // namespace

std::string Where(std::string_view text, size_t offset) {
  size_t line = 1, column = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c == '\n') { ++line; column = 1; }
    else if ((c & 0xC0) != 0x80) ++column;  // count characters, not UTF-8 continuation bytes
  }
  return "line " + std::to_string(line) + ", column " + std::to_string(column);
}

StatusOr<std::vector<Token>> Tokenize(std::string_view text) { return Lexer(text).Run(); }

std::string Upper(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

// Built-in functions: name -> (min, max) arguments.
const std::map<std::string, std::pair<int, int>>& Builtins() {
  static const std::map<std::string, std::pair<int, int>> k = {
      {"BOUND", {1, 1}},     {"REGEX", {2, 3}},     {"LANG", {1, 1}},      {"LANGMATCHES", {2, 2}},
      {"DATATYPE", {1, 1}},  {"STR", {1, 1}},       {"IRI", {1, 1}},       {"URI", {1, 1}},
      {"ISIRI", {1, 1}},     {"ISURI", {1, 1}},     {"ISLITERAL", {1, 1}}, {"ISBLANK", {1, 1}},
      {"ISNUMERIC", {1, 1}}, {"SAMETERM", {2, 2}},  {"STRLEN", {1, 1}},    {"CONTAINS", {2, 2}},
      {"STRSTARTS", {2, 2}}, {"STRENDS", {2, 2}},   {"UCASE", {1, 1}},     {"LCASE", {1, 1}},
      {"COALESCE", {1, 99}}, {"IF", {3, 3}},
  };
  return k;
}
bool IsAggregateName(const std::string& u) {
  return u == "COUNT" || u == "SUM" || u == "MIN" || u == "MAX" || u == "SAMPLE" || u == "AVG" || u == "GROUP_CONCAT";
}

}  // namespace cage::kg::sparql_internal

namespace cage::kg {

bool LooksLikeSparql(std::string_view text) {
  size_t i = 0;
  while (i < text.size()) {
    if (std::isspace(static_cast<unsigned char>(text[i]))) ++i;
    else if (text[i] == '#') while (i < text.size() && text[i] != '\n') ++i;
    else break;
  }
  size_t end = i;
  while (end < text.size() && std::isalpha(static_cast<unsigned char>(text[end]))) ++end;
  const std::string word = sparql_internal::Upper(text.substr(i, end - i));
  // SPARQL Update's verbs too, so that they are refused as such ("queries never write").
  return word == "PREFIX" || word == "BASE" || word == "SELECT" || word == "ASK" || word == "CONSTRUCT" ||
         word == "DESCRIBE" || word == "INSERT" || word == "DELETE" || word == "LOAD" || word == "CLEAR" ||
         word == "DROP" || word == "CREATE" || word == "WITH";
}

}  // namespace cage::kg
