// Wall time for reports, log lines and benchmarks: one definition of "seconds since".
//
//   const auto start = std::chrono::steady_clock::now();
//   ...
//   std::printf("took %.3f s\n", SecondsSince(start));
#pragma once

#include <chrono>

namespace cage {

// Seconds of the steady clock elapsed since `since`.
inline double SecondsSince(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace cage
