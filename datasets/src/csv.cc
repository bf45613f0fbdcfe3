#include "cage/datasets/csv.h"

#include "cage/kg/input.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

namespace cage::datasets {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

std::string BaseName(const std::string& path) {
  auto slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

}  // namespace

int CsvTable::Column(std::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

StatusOr<int> CsvTable::RequireColumn(std::string_view name) const {
  int c = Column(name);
  if (c < 0) return ParseError(file + ":" + std::to_string(header_line) + ": missing column '" + std::string(name) + "'");
  return c;
}

std::string CsvTable::Where(const CsvRow& row) const { return file + ":" + std::to_string(row.line); }

StatusOr<CsvTable> ParseCsv(std::string_view text, std::string file) {
  CsvTable table;
  table.file = std::move(file);
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);

  std::vector<CsvRow> rows;
  CsvRow row;
  std::string cell;
  int line = 1;
  row.line = 1;
  bool in_quotes = false, cell_was_quoted = false, row_has_content = false;
  int quote_line = 0;
  auto end_cell = [&] {
    row.cells.push_back(std::move(cell));
    cell.clear();
    cell_was_quoted = false;
  };
  auto end_row = [&] {
    end_cell();
    // A blank line is one empty unquoted cell: skip it.
    if (row_has_content) rows.push_back(std::move(row));
    row = CsvRow{};
    row_has_content = false;
  };
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (in_quotes) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"') {
          cell.push_back('"');
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        if (c == '\n') ++line;
        cell.push_back(c);
      }
      continue;
    }
    if (c == '"') {
      if (!cell.empty() || cell_was_quoted)
        return ParseError(table.file + ":" + std::to_string(line) + ": stray quote inside an unquoted cell");
      in_quotes = true;
      cell_was_quoted = true;
      row_has_content = true;
      quote_line = line;
    } else if (c == ',') {
      end_cell();
      row_has_content = true;
    } else if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') {
      // CRLF: the '\n' ends the row.
    } else if (c == '\n') {
      end_row();
      ++line;
      row.line = line;
    } else {
      if (cell_was_quoted)
        return ParseError(table.file + ":" + std::to_string(line) + ": text after a closing quote");
      cell.push_back(c);
      row_has_content = true;
    }
  }
  if (in_quotes) return ParseError(table.file + ":" + std::to_string(quote_line) + ": unterminated quoted cell");
  end_row();

  if (rows.empty()) return ParseError(table.file + ": empty file (no header)");
  table.header = std::move(rows.front().cells);
  table.header_line = rows.front().line;
  rows.erase(rows.begin());
  table.rows = std::move(rows);
  return table;
}

StatusOr<CsvTable> ReadCsvFile(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, kg::ReadInputFile(path, kg::InputKind::kDataset));
  return ParseCsv(text, BaseName(path));
}

std::optional<long long> ParseCsvInteger(std::string_view cell) {
  cell = Trim(cell);
  if (cell.empty()) return std::nullopt;
  if (cell.front() == '+') cell.remove_prefix(1);
  long long v = 0;
  auto [ptr, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  if (ec != std::errc() || ptr != cell.data() + cell.size()) return std::nullopt;
  return v;
}

std::optional<double> ParseCsvDouble(std::string_view cell, bool allow_nan) {
  cell = Trim(cell);
  if (cell.empty()) return std::nullopt;
  if (cell.front() == '+') cell.remove_prefix(1);
  double v = 0;
  auto [ptr, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  if (ec != std::errc() || ptr != cell.data() + cell.size()) return std::nullopt;
  if (std::isinf(v)) return std::nullopt;
  if (std::isnan(v) && !allow_nan) return std::nullopt;
  return v;
}

}  // namespace cage::datasets
