// The model file reader (WideDeepModel::Deserialize). With the first byte odd the rest is
// taken as a payload and sealed with a correct header and checksum, so that the payload
// parser is reached; otherwise the bytes are a whole file. Invariant: a loaded model predicts
// finite probabilities (or says why it cannot) on the toy graph.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "../embeddings/model_file_util.h"
#include "../embeddings/toy_graph.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/triple_store.h"
#include "fuzz_util.h"

namespace {

struct Toy {
  std::unique_ptr<cage::kg::TripleStore> store = cage::kg::TripleStore::InMemory();
  cage::embeddings::ExampleSet set;
  std::string real;  // a real model file (its magic and version seal the fuzzer's payloads)
  Toy() {
    cage::embeddings::testing::BuildToyGraph(*store, 2);
    auto s = cage::embeddings::ExtractExamples(*store);
    FUZZ_CHECK(s.ok(), "toy examples");
    set = std::move(*s);
    cage::embeddings::ModelOptions o;
    o.epochs = 1;
    auto m = cage::embeddings::WideDeepModel::Train(set, o);
    FUZZ_CHECK(m.ok(), "toy model");
    real = (*m)->Serialize();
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
    file = cage::embeddings::testing::SealModelPayload(toy.real, rest);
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
