// kg/input.h: text that cannot mean one thing everywhere (NUL, invalid UTF-8) and files that
// must not be read (devices, FIFOs, directories, files over their bound) — issue 17 rows 2-4.
#include "cage/kg/input.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>

namespace cage::kg {
namespace {

namespace fs = std::filesystem;

fs::path TempDir() {
  static const fs::path d = [] {
    fs::path p = fs::temp_directory_path() / ("cage_input_test_" + std::to_string(getpid()));
    fs::create_directories(p);
    return p;
  }();
  return d;
}

TEST(InputText, NulAndInvalidUtf8AreFoundWithTheirOffset) {
  EXPECT_FALSE(FindBadText("handover"));
  EXPECT_FALSE(FindBadText("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x8d\xb5"));  // é € 🍵
  const auto nul = FindBadText(std::string("handover\0junk", 13));
  ASSERT_TRUE(nul);
  EXPECT_EQ(nul->offset, 8u);
  EXPECT_STREQ(nul->reason, "a NUL byte");
  for (const char* bad : {"\xff", "a\xc0\xaf", "\xe0\x80\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xc3", "\xe2\x82"}) {
    const auto b = FindBadText(bad);
    ASSERT_TRUE(b) << bad;
    EXPECT_STREQ(b->reason, "bytes that are not valid UTF-8");
  }
  const Status s = CheckText(std::string("a\0x", 3), "grasps[0].id");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "grasps[0].id: contains a NUL byte at byte 1 (text must be UTF-8 without NUL bytes)");
}

TEST(InputFile, DevicesFifosDirectoriesAndOversizedFilesAreRefusedSayingWhy) {
  const auto t0 = std::chrono::steady_clock::now();
  auto zero = ReadInputFile("/dev/zero", InputKind::kRequest);
  ASSERT_FALSE(zero.ok());
  EXPECT_EQ(zero.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(zero.status().message().find("request file /dev/zero is a device"), std::string::npos) << zero.status().message();

  const std::string fifo = (TempDir() / "fifo").string();
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  auto pipe = ReadInputFile(fifo, InputKind::kModel);  // no writer: must not block
  ASSERT_FALSE(pipe.ok());
  EXPECT_NE(pipe.status().message().find("is a FIFO"), std::string::npos) << pipe.status().message();

  auto dir = ReadInputFile(TempDir().string(), InputKind::kGraph);
  ASSERT_FALSE(dir.ok());
  EXPECT_NE(dir.status().message().find("is a directory"), std::string::npos) << dir.status().message();

  // A 1 GB sparse file: refused from its size alone, nothing read.
  const std::string sparse = (TempDir() / "sparse.json").string();
  {
    const int fd = open(sparse.c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0600);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(ftruncate(fd, 1LL << 30), 0);
    close(fd);
  }
  auto big = ReadInputFile(sparse, InputKind::kRequest);
  ASSERT_FALSE(big.ok());
  EXPECT_EQ(big.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(big.status().message().find("1073741824 bytes, above the bound of 67108864"), std::string::npos)
      << big.status().message();
  EXPECT_EQ(CheckInputFile(sparse, InputKind::kRequest).code(), StatusCode::kOutOfRange);
  EXPECT_TRUE(CheckInputFile(sparse, InputKind::kStore).ok()) << "a store may be larger";

  EXPECT_EQ(ReadInputFile((TempDir() / "missing").string(), InputKind::kDataset).status().code(), StatusCode::kNotFound);
  const std::string ok = (TempDir() / "ok.txt").string();
  std::ofstream(ok) << "hello";
  auto text = ReadInputFile(ok, InputKind::kConfig);
  ASSERT_TRUE(text.ok()) << text.status().ToString();
  EXPECT_EQ(*text, "hello");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0)
      << "refusals are immediate (the probe saw /dev/zero read for ever)";
  fs::remove_all(TempDir());
}

}  // namespace
}  // namespace cage::kg
