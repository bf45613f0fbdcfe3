// Test-only: seeded byte-level mutations of valid inputs, and the bookkeeping the parser
// robustness tests share (outcome counts, whole-file reads and writes).
//
// Mutator::Mutate applies 1-4 of: flip a bit, overwrite a byte with an "interesting" one, insert a
// token of the format's own syntax, delete a range, duplicate a range, truncate. The same rng
// state gives the same mutant, so a failure names its iteration and can be replayed.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::testing {

class Mutator {
 public:
  Mutator(uint64_t seed, std::vector<std::string> tokens) : rng_(seed), tokens_(std::move(tokens)) {}

  std::string Mutate(std::string s) {
    const int rounds = 1 + static_cast<int>(Below(4));
    for (int i = 0; i < rounds; ++i) MutateOnce(s);
    return s;
  }

  std::mt19937_64& rng() { return rng_; }

 private:
  size_t Below(size_t n) { return n == 0 ? 0 : std::uniform_int_distribution<size_t>(0, n - 1)(rng_); }

  void MutateOnce(std::string& s) {
    static constexpr char kInteresting[] = {'\0', '\xff', '\x80', '"', '\\', '{', '}', '[', ']', ',', ':',
                                            '.', '-', 'e', '9', ' ', '\n', '<', '>', '@', '#', '?', '_'};
    switch (Below(6)) {
      case 0:
        if (!s.empty()) s[Below(s.size())] ^= static_cast<char>(1u << Below(8));
        break;
      case 1:
        if (!s.empty()) s[Below(s.size())] = kInteresting[Below(sizeof(kInteresting))];
        break;
      case 2:
        if (!tokens_.empty()) s.insert(Below(s.size() + 1), tokens_[Below(tokens_.size())]);
        break;
      case 3:
        if (!s.empty()) {
          size_t at = Below(s.size());
          s.erase(at, 1 + Below(std::min<size_t>(16, s.size() - at)));
        }
        break;
      case 4:
        if (!s.empty()) {
          size_t at = Below(s.size()), n = 1 + Below(std::min<size_t>(32, s.size() - at));
          s.insert(Below(s.size() + 1), s.substr(at, n));
        }
        break;
      default:
        s.resize(Below(s.size() + 1));
        break;
    }
  }

  std::mt19937_64 rng_;
  std::vector<std::string> tokens_;
};

// Counts outcomes so each test can check that its mutants reach both the accepting and the
// rejecting paths (a mutator that only produced garbage, or nothing new, would test little).
// A rejection must carry a message.
struct Outcomes {
  int accepted = 0, rejected = 0;
  void Check(const Status& status, int iteration) {
    if (status.ok()) {
      ++accepted;
      return;
    }
    ++rejected;
    EXPECT_NE(status.code(), StatusCode::kOk);
    EXPECT_FALSE(status.message().empty()) << "iteration " << iteration;
  }
};

inline std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void WriteAll(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

}  // namespace cage::testing
