// The two small hashes CAGE writes by hand, each defined once here. Content hashes that are
// new (the store's row checksums, model ids) use XXH3 (libxxhash) instead; these two stay for
// what fixes them:
//
//   Fnv1a64(bytes)  64-bit FNV-1a as CAGE has always computed it: the model file's checksum
//                   (embeddings/model.h, "Save"; the format fixes it, so files written by earlier
//                   builds stay readable) and the replica names' rendezvous order
//                   (api/src/replicas.cc). NOTE its offset basis, 1469598103934665603, is the
//                   standard 14695981039346656037 without its last digit: the first model files
//                   were sealed so, and changing it would make every stored model unreadable.
//                   The FNV prime and the steps are the standard ones.
//   SplitMix64(x)   the output of SplitMix64 for state x (x + the golden gamma, then its
//                   finaliser): spreads the bits of a 64-bit value; not a seeded generator.
//   Mix64(x)        that finaliser alone (SplitMix64(x) = Mix64(x + the golden gamma)), for
//                   callers that combine values into x themselves.
//
// All are pure functions of their input, the same on every machine and build.
#pragma once

#include <cstdint>
#include <string_view>

namespace cage {

inline uint64_t Fnv1a64(std::string_view bytes) {
  uint64_t h = 1469598103934665603ull;  // CAGE's offset basis (see above), not the standard one
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ull;  // FNV prime
  return h;
}

inline uint64_t Mix64(uint64_t x) {
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

inline uint64_t SplitMix64(uint64_t x) { return Mix64(x + 0x9e3779b97f4a7c15ull); }

}  // namespace cage
