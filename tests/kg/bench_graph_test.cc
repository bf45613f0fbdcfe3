// The benchmark runs end to end on a small graph (both stores find the same rows; the figures
// themselves are only printed, never asserted).
#include "bench_graph.h"

#include <gtest/gtest.h>

#include <iostream>

namespace cage::kg {
namespace {

TEST(GraphBench, SmallRunProducesEveryRow) {
  GraphBenchOptions options;
  options.triples = 20'000;
  options.batch_size = 5'000;
  options.lookups = 2'000;
  auto summary = RunGraphBenchmark(options);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->triples, 20'000u);
  ASSERT_EQ(summary->rows.size(), 8u);
  for (const auto& row : summary->rows) EXPECT_GT(row.ours, 0) << row.what;
  const std::string table = summary->ToTable();
  EXPECT_NE(table.find("memory per triple"), std::string::npos);
  EXPECT_NE(table.find("sord/cage"), std::string::npos);
  std::cout << table;
}

}  // namespace
}  // namespace cage::kg
