#include "cage/datasets/csv.h"

#include <cmath>

#include <gtest/gtest.h>

namespace cage::datasets {
namespace {

TEST(Csv, ParsesQuotedCellsAndLineNumbers) {
  auto t = ParseCsv("a,b,c\r\n1,\"x,y\",\"say \"\"hi\"\"\"\n\n2,\"two\nlines\",z", "t.csv");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->header, (std::vector<std::string>{"a", "b", "c"}));
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_EQ(t->rows[0].cells[1], "x,y");
  EXPECT_EQ(t->rows[0].cells[2], "say \"hi\"");
  EXPECT_EQ(t->rows[0].line, 2);
  EXPECT_EQ(t->rows[1].line, 4);  // the blank line 3 is skipped
  EXPECT_EQ(t->rows[1].cells[1], "two\nlines");
  EXPECT_EQ(t->Where(t->rows[1]), "t.csv:4");
  EXPECT_EQ(t->Column("c"), 2);
  EXPECT_EQ(t->Column("d"), -1);
}

TEST(Csv, KeepsEmptyCells) {
  auto t = ParseCsv("a,b,c\n,,\n", "t.csv");
  ASSERT_TRUE(t.ok());
  ASSERT_EQ(t->rows.size(), 1u);
  EXPECT_EQ(t->rows[0].cells.size(), 3u);
}

TEST(Csv, UnterminatedQuoteIsParseErrorWithLine) {
  auto t = ParseCsv("a,b\n1,2\n3,\"open\n", "bad.csv");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kParseError);
  EXPECT_NE(t.status().message().find("bad.csv:3"), std::string::npos) << t.status().message();
}

TEST(Csv, StrayQuoteIsRejected) {
  EXPECT_FALSE(ParseCsv("a,b\nx\"y,2\n", "s.csv").ok());
  EXPECT_FALSE(ParseCsv("a,b\n\"x\"y,2\n", "s.csv").ok());
}

TEST(Csv, NumbersParseWholeCells) {
  EXPECT_EQ(ParseCsvInteger(" 42 "), 42);
  EXPECT_EQ(ParseCsvInteger("-1"), -1);
  EXPECT_FALSE(ParseCsvInteger("4x").has_value());
  EXPECT_FALSE(ParseCsvInteger("").has_value());
  EXPECT_DOUBLE_EQ(*ParseCsvDouble("0.25"), 0.25);
  EXPECT_DOUBLE_EQ(*ParseCsvDouble("1e-3"), 1e-3);
  EXPECT_FALSE(ParseCsvDouble("0.2.5").has_value());
  EXPECT_FALSE(ParseCsvDouble("nan").has_value());
  EXPECT_TRUE(std::isnan(*ParseCsvDouble("nan", true)));
  EXPECT_FALSE(ParseCsvDouble("inf", true).has_value());
}

}  // namespace
}  // namespace cage::datasets
