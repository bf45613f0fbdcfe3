// What the two query front ends (query.cc, sparql_results.cc) share to write their results.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace cage::kg {

// `s` with '"', '\\' and control characters escaped, for use between JSON double quotes.
std::string JsonEscape(std::string_view s);

// An aligned text table: "?var" headers, a rule, one line per row, then "N rows" (and
// " (limit reached)" when `truncated`).
std::string FormatResultTable(const std::vector<std::string>& variables,
                              const std::vector<std::vector<std::string>>& cells, bool truncated);

}  // namespace cage::kg
