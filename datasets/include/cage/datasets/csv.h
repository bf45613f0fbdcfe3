// A small, strict CSV reader (RFC 4180 subset) for the benchmark files under datasets/.
//
// Reads a whole file into rows of string cells, remembering the line each row starts on so
// that importers can report "labels.csv:123: ...". Supports quoted cells ("a,b", "say ""hi"""),
// quoted line breaks, LF and CRLF line ends, a missing final line break and a UTF-8 BOM. Blank
// lines are skipped. It never throws: an unterminated quote is a kParseError with file:line.
//
//   auto table = ReadCsvFile("objects.csv");
//   if (!table.ok()) return table.status();
//   int col = table->Column("object_id");          // -1 when absent
//   for (const CsvRow& row : table->rows) Use(row.line, row.cells[col]);
//
// Number helpers parse a whole cell (no trailing junk) with std::from_chars.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::datasets {

struct CsvRow {
  int line = 0;  // 1-based line number in the file where the row starts
  std::vector<std::string> cells;
};

struct CsvTable {
  std::string file;  // name used in messages (the file's base name)
  std::vector<std::string> header;
  int header_line = 0;
  std::vector<CsvRow> rows;  // data rows, header excluded

  // Index of a header column, -1 if there is none with that name.
  int Column(std::string_view name) const;
  // Index of a required column, or kParseError "file:line: missing column 'name'".
  StatusOr<int> RequireColumn(std::string_view name) const;
  // "file:line" for messages.
  std::string Where(const CsvRow& row) const;
};

// Parses CSV text; `file` names it in error messages. The first non-blank row is the header.
StatusOr<CsvTable> ParseCsv(std::string_view text, std::string file);
// Reads and parses a file (kNotFound / kIoError when it cannot be read).
StatusOr<CsvTable> ReadCsvFile(const std::string& path);

// Whole-cell number parsing (surrounding spaces allowed). ParseCsvDouble accepts "nan" only
// when `allow_nan` (returning NaN); infinities are always rejected.
std::optional<long long> ParseCsvInteger(std::string_view cell);
std::optional<double> ParseCsvDouble(std::string_view cell, bool allow_nan = false);

}  // namespace cage::datasets
