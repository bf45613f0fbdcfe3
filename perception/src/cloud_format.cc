// Why these rules: each mirrors what PCL 1.13's readers (io/src/pcd_io.cpp, io/src/ply_io.cpp,
// io/include/pcl/io/ply/ply_parser.h) do with a file, so that a file passing here is parsed by
// PCL the way it reads, within PCL's buffers. See cloud_format_internal.h.
#include "cloud_format_internal.h"

#include "cage/perception/io.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <set>
#include <vector>

namespace cage::perception::internal {
namespace {

// The cloud PCL builds (points x bytes per point) stays below this, whatever the header says
// (PCL allocates it before reading a single point).
constexpr uint64_t kMaxCloudBytes = uint64_t{1} << 30;
constexpr size_t kMaxFields = 256;
constexpr uint64_t kMaxCount = 4096;  // values of one PCD field
constexpr uint64_t kMaxPoints = std::numeric_limits<uint32_t>::max();  // PCL keeps width x height in 32 bits

// A line without its '\n' (and without the '\r' before it, when `crlf`). `raw_empty`: the
// line had no byte at all before its end.
struct Line {
  std::string_view text;
  size_t number = 0;
  bool raw_empty = false;
  bool had_cr = false;
};

class LineReader {
 public:
  LineReader(std::string_view bytes, size_t pos, size_t number) : bytes_(bytes), pos_(pos), number_(number) {}
  bool Next(Line* line) {
    if (pos_ >= bytes_.size()) return false;
    size_t end = bytes_.find('\n', pos_);
    const size_t stop = end == std::string_view::npos ? bytes_.size() : end;
    line->text = bytes_.substr(pos_, stop - pos_);
    line->raw_empty = line->text.empty();
    line->had_cr = !line->text.empty() && line->text.back() == '\r';
    if (line->had_cr) line->text.remove_suffix(1);
    line->number = ++number_;
    pos_ = end == std::string_view::npos ? bytes_.size() : end + 1;
    return true;
  }
  size_t pos() const { return pos_; }
  size_t number() const { return number_; }

 private:
  std::string_view bytes_;
  size_t pos_;
  size_t number_;
};

std::vector<std::string_view> Tokens(std::string_view s, std::string_view delimiters) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (true) {
    i = s.find_first_not_of(delimiters, i);
    if (i == std::string_view::npos) return out;
    size_t j = s.find_first_of(delimiters, i);
    if (j == std::string_view::npos) j = s.size();
    out.push_back(s.substr(i, j - i));
    i = j;
  }
}

// A token as it may appear in a message: printable, at most 40 bytes.
std::string Shown(std::string_view t) {
  std::string out;
  for (char c : t.substr(0, 40)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (t.size() > 40) out += "...";
  return "'" + out + "'";
}

// Header text: printable ASCII and tabs.
bool Printable(std::string_view s) {
  for (unsigned char c : s)
    if ((c < 0x20 && c != '\t') || c >= 0x7f) return false;
  return true;
}

// A scalar type of PCD (TYPE x SIZE) or PLY (char ... double).
struct Scalar {
  char kind = 0;  // 'I', 'U', 'F'
  int bytes = 0;
};

std::optional<uint64_t> ParseUnsigned(std::string_view t, uint64_t max) {
  uint64_t v = 0;
  auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || end != t.data() + t.size() || v > max) return std::nullopt;
  return v;
}

bool IsNan(std::string_view t) {
  return t.size() == 3 && (t[0] | 0x20) == 'n' && (t[1] | 0x20) == 'a' && (t[2] | 0x20) == 'n';
}

// Whether `t` is a value of `type` in a text file: an integer in the type's range, or a finite
// number in a float's range (and "nan", in any case, for floats only when `nan_ok`).
bool ValidValue(std::string_view t, Scalar type, bool nan_ok) {
  if (t.empty()) return false;
  if (type.kind == 'F') {
    if (IsNan(t)) return nan_ok;
    double v = 0;
    auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (ec != std::errc() || end != t.data() + t.size() || !std::isfinite(v)) return false;
    return type.bytes == 8 || std::abs(v) <= std::numeric_limits<float>::max();
  }
  const int bits = 8 * type.bytes;
  if (type.kind == 'U') {
    const uint64_t max = bits == 64 ? std::numeric_limits<uint64_t>::max() : (uint64_t{1} << bits) - 1;
    return ParseUnsigned(t, max).has_value();
  }
  int64_t v = 0;
  auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || end != t.data() + t.size()) return false;
  if (bits == 64) return true;
  const int64_t lim = int64_t{1} << (bits - 1);
  return v >= -lim && v < lim;
}

const char* ValueRule(Scalar type) {
  if (type.kind == 'F') return "a finite number";
  return type.kind == 'U' ? "an unsigned integer in range" : "an integer in range";
}

// ---- PCD -----------------------------------------------------------------------------------

struct PcdField {
  std::string_view name;
  Scalar type;
  uint64_t count = 1;
};

}  // namespace

Status CheckPcdFile(std::string_view bytes, const std::string& path) {
  auto bad = [&](size_t line, const std::string& why) {
    return ParseError(path + ":" + std::to_string(line) + ": " + why + " (PCD)");
  };
  // The header keys in the order PCD requires; VERSION, COUNT, HEIGHT and VIEWPOINT may be left out.
  static constexpr const char* kKeys[] = {"VERSION", "FIELDS", "SIZE",      "TYPE",   "COUNT",
                                          "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  static constexpr bool kRequired[] = {false, true, true, true, false, true, false, false, true, true};
  constexpr int kKeyCount = 10;
  std::vector<PcdField> fields;
  uint64_t width = 0, height = 1, points = 0;
  std::string_view data;
  int next = 0;
  LineReader lines(bytes, 0, 0);
  Line l;
  while (data.empty()) {
    if (!lines.Next(&l)) return bad(lines.number(), "the header ends before its DATA line");
    if (l.raw_empty || l.text.empty()) return bad(l.number, "blank line in the header");
    const auto tok = Tokens(l.text, " \t");
    if (tok.empty()) return bad(l.number, "a header line of spaces only");
    if (tok[0][0] == '#') continue;  // a comment (PCL: the first word starts with '#')
    if (!Printable(l.text)) return bad(l.number, "a header line with control or non-ASCII bytes");
    int key = 0;
    while (key < kKeyCount && tok[0] != kKeys[key]) ++key;
    if (key == kKeyCount) return bad(l.number, "unknown header line " + Shown(tok[0]));
    if (key < next)
      return bad(l.number, std::string(kKeys[key]) + " repeated or out of order (the order is VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT VIEWPOINT POINTS DATA)");
    for (int k = next; k < key; ++k)
      if (kRequired[k]) return bad(l.number, std::string(kKeys[k]) + " missing before " + kKeys[key]);
    next = key + 1;
    const std::vector<std::string_view> args(tok.begin() + 1, tok.end());
    const std::string what = kKeys[key];
    if (key != 1 && key != 0 && key != 7 && key <= 4 && args.size() != fields.size())
      return bad(l.number, what + " has " + std::to_string(args.size()) + " values for " + std::to_string(fields.size()) + " FIELDS");
    switch (key) {
      case 0:  // VERSION
        if (args.size() != 1 || (args[0] != "0.7" && args[0] != ".7" && args[0] != "0.6" && args[0] != ".6"))
          return bad(l.number, "VERSION must be 0.7 or 0.6");
        break;
      case 1:  // FIELDS
        if (args.empty() || args.size() > kMaxFields)
          return bad(l.number, "FIELDS must name 1 to " + std::to_string(kMaxFields) + " fields");
        for (std::string_view name : args) {
          for (char c : name)
            if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_'))
              return bad(l.number, "field name " + Shown(name) + " (letters, digits and _ only)");
          if (name != "_")
            for (const PcdField& f : fields)
              if (f.name == name) return bad(l.number, "field " + Shown(name) + " named twice");
          fields.push_back({name, {}, 1});
        }
        break;
      case 2:  // SIZE
        for (size_t i = 0; i < args.size(); ++i) {
          const auto v = ParseUnsigned(args[i], 8);
          if (!v || (*v != 1 && *v != 2 && *v != 4 && *v != 8))
            return bad(l.number, "SIZE of field " + Shown(fields[i].name) + " must be 1, 2, 4 or 8, not " + Shown(args[i]));
          fields[i].type.bytes = static_cast<int>(*v);
        }
        break;
      case 3:  // TYPE
        for (size_t i = 0; i < args.size(); ++i) {
          if (args[i] != "F" && args[i] != "U" && args[i] != "I")
            return bad(l.number, "TYPE of field " + Shown(fields[i].name) + " must be F, U or I, not " + Shown(args[i]));
          fields[i].type.kind = args[i][0];
          if (fields[i].type.kind == 'F' && fields[i].type.bytes != 4 && fields[i].type.bytes != 8)
            return bad(l.number, "field " + Shown(fields[i].name) + " is TYPE F with SIZE " + std::to_string(fields[i].type.bytes) + " (F is SIZE 4 or 8)");
        }
        break;
      case 4:  // COUNT
        for (size_t i = 0; i < args.size(); ++i) {
          const auto v = ParseUnsigned(args[i], kMaxCount);
          if (!v || *v == 0)
            return bad(l.number, "COUNT of field " + Shown(fields[i].name) + " must be 1 to " + std::to_string(kMaxCount) + ", not " + Shown(args[i]));
          fields[i].count = *v;
        }
        break;
      case 5:  // WIDTH
      case 6:  // HEIGHT
      case 8: {  // POINTS
        const auto v = args.size() == 1 ? ParseUnsigned(args[0], kMaxPoints) : std::nullopt;
        if (!v || *v == 0) return bad(l.number, what + " must be one integer from 1 to " + std::to_string(kMaxPoints));
        (key == 5 ? width : key == 6 ? height : points) = *v;
        if (key == 8 && width * height != points)
          return bad(l.number, "POINTS " + std::to_string(points) + " is not WIDTH x HEIGHT (" + std::to_string(width) + " x " +
                                   std::to_string(height) + ")");
        break;
      }
      case 7:  // VIEWPOINT
        if (args.size() != 7) return bad(l.number, "VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)");
        for (std::string_view a : args)
          if (!ValidValue(a, {'F', 4}, false)) return bad(l.number, "VIEWPOINT value " + Shown(a) + " is not a finite number");
        break;
      case 9:  // DATA
        if (args.size() != 1 || (args[0] != "ascii" && args[0] != "binary" && args[0] != "binary_compressed"))
          return bad(l.number, "DATA must be ascii, binary or binary_compressed");
        data = args[0];
        break;
    }
  }
  const size_t header_lines = l.number;
  // What LoadCloudFile takes from the cloud must be there in the types PCL converts.
  auto field = [&](std::string_view name) -> const PcdField* {
    for (const PcdField& f : fields)
      if (f.name == name) return &f;
    return nullptr;
  };
  for (const char* name : {"x", "y", "z"}) {
    const PcdField* f = field(name);
    if (!f) return bad(header_lines, std::string("no field ") + name);
    if (f->type.kind != 'F' || f->type.bytes != 4 || f->count != 1)
      return bad(header_lines, std::string("field ") + name + " must be TYPE F SIZE 4 COUNT 1");
  }
  for (const char* name : {"rgb", "rgba"}) {
    const PcdField* f = field(name);
    if (f && (f->type.bytes != 4 || f->count != 1 || f->type.kind == 'I'))
      return bad(header_lines, std::string("field ") + name + " must be TYPE F or U, SIZE 4, COUNT 1");
  }
  const int normals = (field("normal_x") != nullptr) + (field("normal_y") != nullptr) + (field("normal_z") != nullptr);
  if (normals != 0 && normals != 3) return bad(header_lines, "normal_x, normal_y and normal_z come together");
  for (const char* name : {"normal_x", "normal_y", "normal_z"}) {
    const PcdField* f = field(name);
    if (f && (f->type.kind != 'F' || f->type.bytes != 4 || f->count != 1))
      return bad(header_lines, std::string("field ") + name + " must be TYPE F SIZE 4 COUNT 1");
  }
  uint64_t point_bytes = 0, values = 0;
  for (const PcdField& f : fields) {
    point_bytes += f.count * static_cast<uint64_t>(f.type.bytes);
    values += f.count;
  }
  if (points > CaptureLimits::kMaxCloudPoints)
    return OutOfRangeError(path + ": " + std::to_string(points) + " POINTS, at most " +
                           std::to_string(CaptureLimits::kMaxCloudPoints) + " allowed (refused before reading)");
  if (points * point_bytes > kMaxCloudBytes)
    return bad(header_lines, std::to_string(points) + " points of " + std::to_string(point_bytes) +
                                 " bytes are above the bound of " + std::to_string(kMaxCloudBytes) + " bytes for a cloud");
  const size_t data_start = lines.pos();

  // PCL's header reader goes on past DATA while lines are empty or comments, and takes the
  // next line for a header line if it starts like one (COUNT, POINTS, ...): refuse such data.
  {
    LineReader after(bytes, data_start, header_lines);
    Line a;
    while (after.Next(&a)) {
      const auto tok = Tokens(a.text, " \t\r\v\f");
      if (a.raw_empty) continue;
      if (tok.empty()) break;
      if (tok[0][0] == '#') continue;
      for (const char* k : {"VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA"})
        if (tok[0].substr(0, std::strlen(k)) == k)
          return bad(a.number, "the data starts like a header line (" + std::string(k) + "): PCL would read it as one");
      break;
    }
  }

  const uint64_t expected = points * point_bytes;
  const uint64_t remaining = bytes.size() - data_start;
  if (data == "binary") {
    if (remaining != expected)
      return bad(header_lines, "binary data is " + std::to_string(remaining) + " bytes, the header implies " +
                                   std::to_string(points) + " x " + std::to_string(point_bytes) + " = " + std::to_string(expected));
    return Status::Ok();
  }
  if (data == "binary_compressed") {
    uint32_t compressed = 0, uncompressed = 0;
    if (remaining < 8) return bad(header_lines, "binary_compressed data shorter than its 8-byte size header");
    std::memcpy(&compressed, bytes.data() + data_start, 4);
    std::memcpy(&uncompressed, bytes.data() + data_start + 4, 4);
    if (uncompressed != expected)
      return bad(header_lines, "binary_compressed data unpacks to " + std::to_string(uncompressed) + " bytes, the header implies " +
                                   std::to_string(expected));
    if (compressed == 0 || uint64_t{compressed} + 8 != remaining)
      return bad(header_lines, "binary_compressed data says " + std::to_string(compressed) + " compressed bytes, the file holds " +
                                   std::to_string(remaining >= 8 ? remaining - 8 : 0));
    return Status::Ok();
  }
  // ascii: one point per non-empty line (PCL skips empty lines only), each with every value.
  LineReader body(bytes, data_start, header_lines);
  uint64_t seen = 0;
  while (body.Next(&l)) {
    if (l.raw_empty) continue;
    const auto tok = Tokens(l.text, " \t\r");
    if (seen == points) {
      if (tok.empty()) continue;
      return bad(l.number, "more data lines than the " + std::to_string(points) + " POINTS");
    }
    if (tok.size() != values)
      return bad(l.number, "point " + std::to_string(seen + 1) + " has " + std::to_string(tok.size()) + " values, the header says " +
                               std::to_string(values));
    size_t t = 0;
    for (const PcdField& f : fields) {
      for (uint64_t c = 0; c < f.count; ++c, ++t) {
        if (f.name == "_") continue;  // padding: PCL skips it
        if (!ValidValue(tok[t], f.type, true))
          return bad(l.number, "value " + Shown(tok[t]) + " of field " + Shown(f.name) + " is not " + ValueRule(f.type));
      }
    }
    ++seen;
  }
  if (seen != points)
    return bad(body.number(), "the header says " + std::to_string(points) + " POINTS, the data has " + std::to_string(seen));
  return Status::Ok();
}

// ---- PLY -----------------------------------------------------------------------------------

namespace {

struct PlyProperty {
  std::string_view name;
  Scalar type;
  bool list = false;
  Scalar count_type;
};

struct PlyElement {
  std::string_view name;
  uint64_t count = 0;
  size_t line = 0;
  std::vector<PlyProperty> properties;
};

std::optional<Scalar> PlyType(std::string_view t) {
  static constexpr struct {
    const char* name;
    const char* old_name;
    Scalar type;
  } kTypes[] = {{"int8", "char", {'I', 1}},   {"uint8", "uchar", {'U', 1}},  {"int16", "short", {'I', 2}},
                {"uint16", "ushort", {'U', 2}}, {"int32", "int", {'I', 4}},    {"uint32", "uint", {'U', 4}},
                {"float32", "float", {'F', 4}}, {"float64", "double", {'F', 8}}};
  for (const auto& k : kTypes)
    if (t == k.name || t == k.old_name) return k.type;
  return std::nullopt;
}

// A binary scalar of `type` at `p`, in the file's byte order, as an integer (count types).
int64_t ReadInteger(const char* p, Scalar type, bool big_endian) {
  unsigned char b[8] = {};
  std::memcpy(b, p, static_cast<size_t>(type.bytes));
  uint64_t u = 0;
  for (int i = 0; i < type.bytes; ++i) {
    const int from = big_endian ? i : type.bytes - 1 - i;
    u = (u << 8) | b[from];
  }
  if (type.kind == 'I' && type.bytes < 8 && (u >> (8 * type.bytes - 1)) & 1) u |= ~uint64_t{0} << (8 * type.bytes);
  return static_cast<int64_t>(u);
}

}  // namespace

Status CheckPlyFile(std::string_view bytes, const std::string& path) {
  auto bad = [&](size_t line, const std::string& why) {
    return ParseError(path + ":" + std::to_string(line) + ": " + why + " (PLY)");
  };
  bool crlf = false;
  if (bytes.substr(0, 4) == "ply\n") {
  } else if (bytes.substr(0, 5) == "ply\r\n") {
    crlf = true;
  } else {
    return bad(1, "not a PLY file (the first line must be 'ply')");
  }
  enum Format { kNone, kAscii, kLittle, kBig } format = kNone;
  std::vector<PlyElement> elements;
  uint64_t width = 0, height = 0;  // PCL's cloud size: obj_info num_cols / num_rows, else the vertex count
  LineReader lines(bytes, 0, 0);
  Line l;
  lines.Next(&l);
  bool ended = false;
  while (!ended) {
    if (!lines.Next(&l)) return bad(lines.number(), "the header ends before end_header");
    if (l.had_cr != crlf) return bad(l.number, crlf ? "a line without CR LF in a CR LF file" : "a CR in the header");
    const auto tok = Tokens(l.text, " \t");
    if (tok.empty()) return bad(l.number, "blank line in the header");
    if (tok[0] == "comment") continue;
    if (!Printable(l.text)) return bad(l.number, "a header line with control or non-ASCII bytes");
    if (format == kNone && tok[0] != "format") return bad(l.number, "the format line must come first");
    if (tok[0] == "format") {
      if (format != kNone) return bad(l.number, "a second format line");
      if (tok.size() != 3 || tok[2] != "1.0")
        return bad(l.number, "the format line must be 'format ascii|binary_little_endian|binary_big_endian 1.0'");
      if (tok[1] == "ascii") format = kAscii;
      else if (tok[1] == "binary_little_endian") format = kLittle;
      else if (tok[1] == "binary_big_endian") format = kBig;
      else return bad(l.number, "unknown format " + Shown(tok[1]));
    } else if (tok[0] == "obj_info") {
      if (tok.size() >= 3 && (tok[1] == "num_cols" || tok[1] == "num_rows")) {
        const auto v = ParseUnsigned(tok[2], std::numeric_limits<int32_t>::max());
        if (!v || tok.size() != 3) return bad(l.number, "obj_info " + std::string(tok[1]) + " must be one integer");
        (tok[1] == "num_cols" ? width : height) = *v;
      }
    } else if (tok[0] == "element") {
      if (tok.size() != 3) return bad(l.number, "the element line must be 'element NAME COUNT'");
      const auto count = ParseUnsigned(tok[2], kMaxPoints);
      if (!count) return bad(l.number, "element count " + Shown(tok[2]) + " is not an integer up to " + std::to_string(kMaxPoints));
      for (const PlyElement& e : elements)
        if (e.name == tok[1]) return bad(l.number, "element " + Shown(tok[1]) + " declared twice");
      if (tok[1] == "range_grid") return bad(l.number, "element range_grid is not supported");
      elements.push_back({tok[1], *count, l.number, {}});
      if (tok[1] == "vertex" && (width == 0 || height == 0)) {
        width = *count;
        height = 1;
      }
    } else if (tok[0] == "property") {
      if (elements.empty()) return bad(l.number, "a property before any element");
      PlyProperty p;
      std::optional<Scalar> type, count_type;
      if (tok.size() == 3) {
        type = PlyType(tok[1]);
        p.name = tok[2];
      } else if (tok.size() == 5 && tok[1] == "list") {
        count_type = PlyType(tok[2]);
        type = PlyType(tok[3]);
        p.name = tok[4];
        p.list = true;
        if (!count_type || count_type->kind == 'F') return bad(l.number, "list count type " + Shown(tok[2]) + " is not an integer type");
      } else {
        return bad(l.number, "the property line must be 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME'");
      }
      if (!type) return bad(l.number, "unknown property type " + Shown(tok[tok.size() - 2]));
      p.type = *type;
      if (count_type) p.count_type = *count_type;
      for (const PlyProperty& q : elements.back().properties)
        if (q.name == p.name) return bad(l.number, "property " + Shown(p.name) + " declared twice");
      elements.back().properties.push_back(p);
    } else if (tok[0] == "end_header") {
      if (tok.size() != 1) return bad(l.number, "text after end_header");
      ended = true;
    } else {
      return bad(l.number, "unknown header line " + Shown(tok[0]));
    }
  }
  const size_t header_lines = l.number;

  // The vertex element, as PCL turns it into cloud fields.
  const PlyElement* vertex = nullptr;
  for (const PlyElement& e : elements)
    if (e.name == "vertex") vertex = &e;
  if (!vertex || vertex->count == 0) return bad(header_lines, "no vertex element with vertices");
  const auto& props = vertex->properties;
  auto find = [&](std::string_view name) -> int {
    for (size_t i = 0; i < props.size(); ++i)
      if (props[i].name == name) return static_cast<int>(i);
    return -1;
  };
  uint64_t point_bytes = 0;
  std::set<std::string_view> pcl_names;  // the cloud's field names after PCL's renaming
  for (const PlyProperty& p : props) {
    if (p.list) return bad(vertex->line, "vertex property " + Shown(p.name) + " is a list (not supported)");
    std::string_view pcl_name = p.name;
    uint64_t bytes_in_cloud = static_cast<uint64_t>(p.type.bytes);
    if (p.name == "red" || p.name == "diffuse_red") {
      pcl_name = "rgb";
      bytes_in_cloud = 4;
    } else if (p.name == "green" || p.name == "blue" || p.name == "alpha" || p.name == "diffuse_green" ||
               p.name == "diffuse_blue") {
      continue;  // stored in red's rgb field
    } else if (p.name == "intensity" && p.type.kind == 'U' && p.type.bytes == 1) {
      bytes_in_cloud = 4;  // PCL stores a uchar intensity as a float
    } else if (p.name == "nx" || p.name == "ny" || p.name == "nz") {
      pcl_name = p.name == "nx" ? "normal_x" : p.name == "ny" ? "normal_y" : "normal_z";
    }
    if (!pcl_names.insert(pcl_name).second)
      return bad(vertex->line, "vertex properties give the cloud field " + Shown(pcl_name) + " twice");
    point_bytes += bytes_in_cloud;
  }
  for (const char* name : {"x", "y", "z"}) {
    const int i = find(name);
    if (i < 0) return bad(vertex->line, std::string("no vertex property ") + name);
    if (props[i].type.kind != 'F' || props[i].type.bytes != 4)
      return bad(vertex->line, std::string("vertex property ") + name + " must be float (float32)");
  }
  // Colour: red green blue [alpha] (or diffuse_*), uchar, one after the other — PCL packs them
  // into one field at red's place and assumes nothing comes between.
  for (const char* prefix : {"", "diffuse_"}) {
    const std::string p(prefix);
    const int r = find(p + "red"), g = find(p + "green"), b = find(p + "blue");
    if (r < 0 && g < 0 && b < 0) continue;
    if (r < 0 || g != r + 1 || b != r + 2)
      return bad(vertex->line, "vertex colour must be " + p + "red " + p + "green " + p + "blue, in this order and together");
    for (int i : {r, g, b})
      if (props[i].type.kind != 'U' || props[i].type.bytes != 1)
        return bad(vertex->line, "vertex colour " + std::string(props[i].name) + " must be uchar");
  }
  if (find("red") >= 0 && find("diffuse_red") >= 0) return bad(vertex->line, "vertex has both red and diffuse_red");
  if (const int a = find("alpha"); a >= 0) {
    const int b = std::max(find("blue"), find("diffuse_blue"));
    if (b < 0 || a != b + 1 || props[a].type.kind != 'U' || props[a].type.bytes != 1)
      return bad(vertex->line, "vertex alpha must be uchar, right after blue");
  }
  const int normals = (find("nx") >= 0) + (find("ny") >= 0) + (find("nz") >= 0);
  if (normals != 0 && normals != 3) return bad(vertex->line, "nx, ny and nz come together");
  for (const char* name : {"nx", "ny", "nz"}) {
    const int i = find(name);
    if (i >= 0 && (props[i].type.kind != 'F' || props[i].type.bytes != 4))
      return bad(vertex->line, std::string("vertex property ") + name + " must be float (float32)");
  }
  if (width * height != vertex->count)
    return bad(header_lines, "obj_info num_cols x num_rows (" + std::to_string(width) + " x " + std::to_string(height) +
                                 ") is not the vertex count " + std::to_string(vertex->count));
  if (vertex->count > CaptureLimits::kMaxCloudPoints)
    return OutOfRangeError(path + ": " + std::to_string(vertex->count) + " vertices, at most " +
                           std::to_string(CaptureLimits::kMaxCloudPoints) + " allowed (refused before reading)");
  if (vertex->count * point_bytes > kMaxCloudBytes)
    return bad(header_lines, std::to_string(vertex->count) + " vertices of " + std::to_string(point_bytes) +
                                 " bytes are above the bound of " + std::to_string(kMaxCloudBytes) + " bytes for a cloud");

  // The data: exactly what the header declares, nothing after it. A camera element's int
  // viewportx / viewporty resize PCL's cloud: they must keep its size.
  const bool big = format == kBig;
  const char* end_of_data = bytes.data() + bytes.size();
  std::optional<int64_t> viewport[2];
  auto camera_value = [&](const PlyElement& e, const PlyProperty& p, int64_t v) {
    if (e.name == "camera" && p.type.kind == 'I' && p.type.bytes == 4) {
      if (p.name == "viewportx") viewport[0] = v;
      if (p.name == "viewporty") viewport[1] = v;
    }
  };
  if (format == kAscii) {
    LineReader body(bytes, lines.pos(), header_lines);
    for (const PlyElement& e : elements) {
      for (uint64_t n = 0; n < e.count; ++n) {
        if (!body.Next(&l)) return bad(body.number(), "the data ends in element " + Shown(e.name) + " (" + std::to_string(n) + " of " + std::to_string(e.count) + ")");
        if (l.had_cr != crlf) return bad(l.number, crlf ? "a line without CR LF in a CR LF file" : "a CR in the data");
        const auto tok = Tokens(l.text, " \t\r\v\f");
        size_t t = 0;
        for (const PlyProperty& p : e.properties) {
          uint64_t items = 1;
          if (p.list) {
            if (t >= tok.size() || !ValidValue(tok[t], p.count_type, false) || tok[t][0] == '-')
              return bad(l.number, "list " + Shown(p.name) + " needs a count (" + ValueRule(p.count_type) + ")");
            items = *ParseUnsigned(tok[t], std::numeric_limits<uint64_t>::max());
            ++t;
          }
          if (tok.size() - t < items)
            return bad(l.number, "element " + Shown(e.name) + " line has fewer values than its properties");
          for (uint64_t i = 0; i < items; ++i, ++t) {
            if (!ValidValue(tok[t], p.type, true))
              return bad(l.number, "value " + Shown(tok[t]) + " of " + Shown(p.name) + " is not " + ValueRule(p.type));
            if (!p.list && p.type.kind == 'I') {
              int64_t v = 0;
              std::from_chars(tok[t].data(), tok[t].data() + tok[t].size(), v);
              camera_value(e, p, v);
            }
          }
        }
        if (t != tok.size()) return bad(l.number, "element " + Shown(e.name) + " line has more values than its properties");
      }
    }
    while (body.Next(&l))
      if (!Tokens(l.text, " \t\r\v\f").empty()) return bad(l.number, "data after the last element");
  } else {
    const char* p = bytes.data() + lines.pos();
    for (const PlyElement& e : elements) {
      bool fixed = e.name != "camera";
      uint64_t instance = 0;
      for (const PlyProperty& q : e.properties) {
        fixed = fixed && !q.list;
        instance += static_cast<uint64_t>(q.type.bytes);
      }
      if (fixed) {  // every instance the same size: no need to walk them
        const uint64_t need = e.count * instance;
        if (instance != 0 && (need / instance != e.count || need > static_cast<uint64_t>(end_of_data - p)))
          return bad(header_lines, "the data ends in element " + Shown(e.name) + " (" + std::to_string(e.count) + " x " +
                                       std::to_string(instance) + " bytes declared, " + std::to_string(end_of_data - p) + " left)");
        p += need;
        continue;
      }
      for (uint64_t n = 0; n < e.count && !e.properties.empty(); ++n) {
        for (const PlyProperty& q : e.properties) {
          uint64_t items = 1;
          if (q.list) {
            if (end_of_data - p < q.count_type.bytes) return bad(header_lines, "the data ends in element " + Shown(e.name));
            const int64_t c = ReadInteger(p, q.count_type, big);
            if (c < 0) return bad(header_lines, "negative list count in element " + Shown(e.name) + " at byte " + std::to_string(p - bytes.data()));
            items = static_cast<uint64_t>(c);
            p += q.count_type.bytes;
          }
          const uint64_t left = static_cast<uint64_t>(end_of_data - p);
          if (items > left / static_cast<uint64_t>(q.type.bytes))
            return bad(header_lines, "the data ends in element " + Shown(e.name) + " at byte " + std::to_string(p - bytes.data()));
          if (!q.list && q.type.kind == 'I') camera_value(e, q, ReadInteger(p, q.type, big));
          p += items * static_cast<uint64_t>(q.type.bytes);
        }
      }
    }
    if (p != end_of_data)
      return bad(header_lines, std::to_string(end_of_data - p) + " bytes after the last element (at byte " +
                                   std::to_string(p - bytes.data()) + ")");
  }
  if (viewport[0] || viewport[1]) {
    const int64_t w = viewport[0].value_or(static_cast<int64_t>(width));
    const int64_t h = viewport[1].value_or(static_cast<int64_t>(height));
    if (w < 0 || h < 0 || static_cast<uint64_t>(w) * static_cast<uint64_t>(h) != vertex->count)
      return bad(header_lines, "camera viewportx x viewporty (" + std::to_string(w) + " x " + std::to_string(h) +
                                   ") is not the vertex count " + std::to_string(vertex->count));
  }
  return Status::Ok();
}

}  // namespace cage::perception::internal
