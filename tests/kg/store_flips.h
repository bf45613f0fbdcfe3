// Test helper: one bit flipped at many places past the first page of a store file, each copy
// opened read-only. The guarantee checked (docs/knowledge-graph.md, "Corruption"): every open
// is kDataLoss saying where (the group of rows, the row, the table being read or the page), or
// it succeeds and the store serves exactly what the unflipped file serves. Each copy is also
// opened with checksums off, counting the flips that would have changed what is served.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "cage/kg/triple_store.h"

namespace cage::kg::testing {

// Everything a store serves: its triples with provenance, decoded, sorted.
inline std::vector<std::string> Dump(const TripleStore& store) {
  std::vector<std::string> out;
  store.Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
    const Statement s = store.Decode(t);
    out.push_back(s.subject.ToCompact() + " " + s.predicate.ToCompact() + " " + s.object.ToCompact() + " " +
                  OriginName(s.provenance.origin) + ":" + s.provenance.source);
    return true;
  });
  std::sort(out.begin(), out.end());
  return out;
}

struct FlipOutcome {
  int trials = 0;
  int detected = 0;                   // kDataLoss saying where
  int unchanged = 0;                  // opened, serving what was written
  int changed_without_checksums = 0;  // opened with checksums off, serving something else
  std::map<std::string, int> where;   // what the messages named -> trials
  std::string ToString() const {
    std::string s = std::to_string(trials) + " flips: " + std::to_string(detected) + " data_loss naming where (";
    for (const auto& [k, n] : where) s += "'" + k + "' " + std::to_string(n) + ", ";
    return s + "), " + std::to_string(unchanged) + " opened with unchanged data; with checksums off " +
           std::to_string(changed_without_checksums) + " would have served changed data";
  }
};

// `store`: a closed store file (no -wal); `scratch`: a path for the flipped copies.
inline void FlipBitsAndOpen(const std::string& store, const std::string& scratch, int trials, uint64_t seed,
                            FlipOutcome* out) {
  std::vector<std::string> expected;
  {
    auto s = TripleStore::Open({.path = store, .read_only = true});
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    expected = Dump(**s);
  }
  std::ifstream in(store, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t page = (static_cast<size_t>(static_cast<unsigned char>(bytes.at(16))) << 8) |
                      static_cast<unsigned char>(bytes.at(17));
  ASSERT_GT(bytes.size(), 40 * page) << "the store spans many pages";
  // What a message may name: a group of rows, a row, the table being read, a page.
  const char* kinds[] = {"terms ", "triples of subjects ", "provenances ", "cage_meta", "page ", "cannot read ",
                         "cannot count the terms and triples", "term ", "provenance ", "the triple ("};
  std::mt19937_64 rng(seed);
  for (int trial = 0; trial < trials; ++trial) {
    const size_t offset = page + rng() % (bytes.size() - page);
    const int bit = static_cast<int>(rng() % 8);
    std::string flipped = bytes;
    flipped[offset] = static_cast<char>(flipped[offset] ^ (1 << bit));
    std::ofstream(scratch, std::ios::binary | std::ios::trunc) << flipped;
    const std::string at = "trial " + std::to_string(trial) + ": bit " + std::to_string(bit) + " of byte " +
                           std::to_string(offset) + " (page " + std::to_string(offset / page + 1) + ")";
    ++out->trials;
    {
      auto unchecked = TripleStore::Open({.path = scratch, .read_only = true, .checksums = false});
      if (unchecked.ok() && Dump(**unchecked) != expected) ++out->changed_without_checksums;
    }
    auto s = TripleStore::Open({.path = scratch, .read_only = true});
    if (s.ok()) {
      ASSERT_EQ(Dump(**s), expected) << at << " changed what the store serves";
      ++out->unchanged;
      continue;
    }
    ASSERT_EQ(s.status().code(), StatusCode::kDataLoss) << at << ": " << s.status().ToString();
    std::string lower = s.status().message();
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    const char* kind = nullptr;
    for (const char* k : kinds)
      if (lower.find(k) != std::string::npos) {
        kind = k;
        break;
      }
    ASSERT_NE(kind, nullptr) << at << ": the error does not say where: " << s.status().message();
    ++out->where[kind];
    ++out->detected;
  }
}

}  // namespace cage::kg::testing
