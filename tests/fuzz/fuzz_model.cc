// The model file reader (WideDeepModel::Deserialize). With the first byte odd the rest is
// taken as a payload and sealed with a correct header and checksum, so that the payload
// parser is reached; otherwise the bytes are a whole file. Invariant: a loaded model predicts
// finite probabilities (or says why it cannot) on the toy graph.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "../embeddings/toy_graph.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/triple_store.h"
#include "fuzz_util.h"

namespace {

uint64_t Fnv1a(std::string_view bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ull;
  return h;
}

struct Toy {
  std::unique_ptr<cage::kg::TripleStore> store = cage::kg::TripleStore::InMemory();
  cage::embeddings::ExampleSet set;
  std::string head;  // magic + version of a real model file
  Toy() {
    cage::embeddings::testing::BuildToyGraph(*store, 2);
    auto s = cage::embeddings::ExtractExamples(*store);
    FUZZ_CHECK(s.ok(), "toy examples");
    set = std::move(*s);
    cage::embeddings::ModelOptions o;
    o.epochs = 1;
    auto m = cage::embeddings::WideDeepModel::Train(set, o);
    FUZZ_CHECK(m.ok(), "toy model");
    head = (*m)->Serialize().substr(0, 12);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  static const Toy toy;
  if (size == 0) return 0;
  const std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  std::string file;
  if (data[0] & 1) {
    file = toy.head;
    const uint64_t n = rest.size(), checksum = Fnv1a(rest);
    file.append(reinterpret_cast<const char*>(&n), 8);
    file += rest;
    file.append(reinterpret_cast<const char*>(&checksum), 8);
  } else {
    file.assign(rest);
  }
  auto model = embeddings::WideDeepModel::Deserialize(file);
  fuzz::CheckError(model.status());
  if (!model.ok()) return 0;
  auto p = (*model)->Predict(toy.set);
  fuzz::CheckError(p.status());
  if (p.ok()) FUZZ_CHECK(p->allFinite(), "a loaded model predicted non-finite probabilities");
  return 0;
}
