// Issue 17, row 5, on the real store: SG14000-R imported (with grasp parts) into a SQLite
// store, then one bit flipped at 200 places past its first page. Every open is kDataLoss
// saying where, or serves exactly what was written (tests/kg/store_flips.h); with the
// checksums off, many of the same flips open and serve changed IRIs and descriptor values —
// what the probe saw.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "../kg/store_flips.h"
#include "cage/datasets/sg14000.h"
#include "test_data.h"

namespace cage::datasets {
namespace {

namespace fs = std::filesystem;

TEST(StoreCorruption, BitFlipsInTheSg14000StoreAreDataLossOrChangeNothing) {
  CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  const fs::path dir = fs::temp_directory_path() / ("cage_store_corruption_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "sg14000.db").string();
  {
    auto store = kg::TripleStore::Open({.path = path});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    auto summary = ImportSg14000(**store, {.dir = cage::testing::Sg14000Dir(), .assign_grasp_parts = true});
    ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  }
  kg::testing::FlipOutcome outcome;
  kg::testing::FlipBitsAndOpen(path, (dir / "flipped.db").string(), 200, 17, &outcome);
  std::printf("SG14000-R store, %zu bytes: %s\n", static_cast<size_t>(fs::file_size(path)), outcome.ToString().c_str());
  EXPECT_GT(outcome.detected, 100);
  EXPECT_GT(outcome.changed_without_checksums, 50) << "the flips do change what a store without checksums serves";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cage::datasets
