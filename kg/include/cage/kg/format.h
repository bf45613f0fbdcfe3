// Number and column formatting shared by every module's reports and traces (the evaluation
// table, the explanation traces, the command line's tables).
//
//   Fixed(0.12345, 3)          -> "0.123"      as printf("%.3f")
//   Fixed(0.5, 2, /*sign=*/true) -> "+0.50"    as printf("%+.2f")
//   PadRight("rank", 6)        -> "rank  "
//
// FixedDigits keeps the digits on the stack for code that formats thousands of numbers (a
// traced rank reply) and appends them to a string it builds anyway.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace cage {

// The digits printf("%.*f", digits, v) — or "%+.*f" with `sign` — writes in the "C" locale,
// exactly (also for NaN, infinities and huge values), several times faster than printf.
class FixedDigits {
 public:
  FixedDigits(double v, int digits, bool sign = false);
  operator std::string_view() const { return {buf_, size_}; }

 private:
  char buf_[400];  // room for any double in fixed notation
  size_t size_ = 0;
};

inline std::string Fixed(double v, int digits, bool sign = false) {
  return std::string(std::string_view(FixedDigits(v, digits, sign)));
}

// `s` followed by spaces up to `width` characters (unchanged when it is longer).
std::string PadRight(std::string_view s, size_t width);

}  // namespace cage
