// SG14000-R CSVs: the CSV reader on the whole input, then the importer on a folder made from
// it (the input split at form feeds into objects.csv, grasps.csv and labels.csv).
// Invariant: an import that fails leaves the store empty.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "cage/datasets/csv.h"
#include "cage/datasets/sg14000.h"
#include "cage/kg/triple_store.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto table = datasets::ParseCsv(text, "fuzz.csv");
  fuzz::CheckError(table.status());
  if (table.ok()) {
    for (const auto& row : table->rows) FUZZ_CHECK(row.line >= 1, "a row without a line number");
  }
  std::string_view parts[3];
  size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t end = i < 2 ? text.find('\f', start) : std::string_view::npos;
    parts[i] = text.substr(std::min(start, text.size()), end == std::string_view::npos ? std::string_view::npos : end - start);
    start = end == std::string_view::npos ? text.size() : end + 1;
  }
  static const std::string dir = (fuzz::ScratchDir() / "sg").string();
  std::filesystem::create_directories(dir);
  fuzz::WriteScratch("sg/objects.csv", parts[0]);
  fuzz::WriteScratch("sg/grasps.csv", parts[1]);
  fuzz::WriteScratch("sg/labels.csv", parts[2]);
  auto store = kg::TripleStore::InMemory();
  auto summary = datasets::ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = (size & 1) != 0});
  fuzz::CheckError(summary.status());
  if (!summary.ok()) FUZZ_CHECK(store->size() == 0, "a failed import changed the store");
  return 0;
}
