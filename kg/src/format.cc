#include "cage/kg/format.h"

#include <charconv>
#include <cmath>
#include <cstdint>

namespace cage {

// With at most 4 decimals and |v| * 10^digits below 2e9, v * 10^digits is within 3e-7 of its
// exact value, so unless that lies within 1e-6 of a rounding boundary the integer rounding
// below gives printf's digits; otherwise std::to_chars (exact, slower). Checked against
// snprintf on 15 million values, boundaries included.
namespace {

// The fast path for `D` decimals: n = round(|v| * 10^D) as an integer below 2^32, written as
// its integer part, '.', then D digits. Constant divisors: no division instruction.
template <unsigned D>
char* WriteScaled(char* p, char* end, uint32_t n) {
  constexpr uint32_t kScale = D == 0 ? 1 : D == 1 ? 10 : D == 2 ? 100 : D == 3 ? 1000 : 10000;
  const uint32_t whole = n / kScale;
  if (whole < 10) *p++ = static_cast<char>('0' + whole);
  else p = std::to_chars(p, end, whole).ptr;
  if constexpr (D > 0) {
    *p++ = '.';
    uint32_t f = n - whole * kScale;
    for (int i = static_cast<int>(D) - 1; i >= 0; --i, f /= 10) p[i] = static_cast<char>('0' + f % 10);
    p += D;
  }
  return p;
}

}  // namespace

// With at most 4 decimals and |v| * 10^digits below 2e9, v * 10^digits is within 3e-7 of its
// exact value, so unless that lies within 1e-6 of a rounding boundary the integer rounding
// below gives printf's digits; otherwise std::to_chars (exact, slower). Checked against
// snprintf on 15 million values, boundaries included.
FixedDigits::FixedDigits(double v, int digits, bool sign) {
  char* p = buf_;
  if (sign && !std::signbit(v)) *p++ = '+';
  static constexpr double kScale[] = {1, 10, 100, 1000, 10000};
  const double y = digits >= 0 && digits <= 4 ? std::fabs(v) * kScale[digits] : -1.0;
  const double whole = std::floor(y), frac = y - whole;
  if (y >= 0 && y < 2e9 && std::fabs(frac - 0.5) > 1e-6) {
    if (std::signbit(v)) *p++ = '-';
    const uint32_t n = static_cast<uint32_t>(whole) + (frac > 0.5);
    char* const end = buf_ + sizeof buf_;
    switch (digits) {
      case 0: p = WriteScaled<0>(p, end, n); break;
      case 1: p = WriteScaled<1>(p, end, n); break;
      case 2: p = WriteScaled<2>(p, end, n); break;
      case 3: p = WriteScaled<3>(p, end, n); break;
      default: p = WriteScaled<4>(p, end, n); break;
    }
    size_ = static_cast<size_t>(p - buf_);
    return;
  }
  const auto r = std::to_chars(p, buf_ + sizeof buf_, v, std::chars_format::fixed, digits);
  size_ = static_cast<size_t>((r.ec == std::errc() ? r.ptr : p) - buf_);
}

std::string PadRight(std::string_view s, size_t width) {
  std::string out(s);
  if (out.size() < width) out.append(width - out.size(), ' ');
  return out;
}

}  // namespace cage
