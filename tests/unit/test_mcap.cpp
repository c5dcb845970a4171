// The MCAP writer and reader (common/mcap.hpp): CRC, record layout, a file cut short, a damaged chunk, merge.
// Foxglove's own reader checks the files of real runs (tests/integration/test_mcap.py).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "common/mcap.hpp"

namespace fs = std::filesystem;
using namespace ncs::mcap;

namespace {

std::string read(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}
void write(const fs::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f << s;
}
std::uint64_t u64_at(const std::string& b, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b[at + i])) << (8 * i);
  return v;
}

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("ncs_test_mcap_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

// 3 chunks of 100 messages on 2 channels: payload "m<i>", log time 1000 + i, sequence i.
void write_sample(const std::string& path) {
  Writer w(path);
  const auto s =
      w.add_schema("ncs::msg::Command", "omgidl", "module ncs { module msg { struct Command { double v; }; }; };");
  const auto a = w.add_channel(s, "ncs/a/command", "cdr");
  const auto b = w.add_channel(s, "ncs/b/command", "cdr", {{"k", "v"}});
  for (int i = 0; i < 300; ++i) {
    const std::string data = "m" + std::to_string(i);
    w.add_message(i % 2 ? b : a, static_cast<std::uint32_t>(i), 1000 + i, 500 + i, data.data(), data.size());
    if (i % 100 == 99) w.flush();
  }
  w.add_metadata({"ncs", {{"x", "1"}}});
  w.add_attachment({1, 2, "a.txt", "text/plain", "hello"});
  w.close();
}

}  // namespace

TEST(Mcap, Crc32OfTheCheckString) {
  EXPECT_EQ(crc32("123456789", 9), 0xCBF43926u);                // CRC-32/ISO-HDLC check value
  EXPECT_EQ(crc32("6789", 4, crc32("12345", 5)), 0xCBF43926u);  // incremental
  EXPECT_EQ(crc32("", 0), 0u);
}

// The eight-bytes-at-a-time CRC equals the plain bitwise definition at every length and split,
// including the tails of 1..7 bytes and unaligned starts.
TEST(Mcap, Crc32EqualsTheBitwiseDefinition) {
  const auto bitwise = [](const unsigned char* b, std::size_t n, std::uint32_t crc) {
    crc = ~crc;
    for (std::size_t i = 0; i < n; ++i) {
      crc ^= b[i];
      for (int k = 0; k < 8; ++k) crc = (crc & 1) ? 0xEDB88320u ^ (crc >> 1) : crc >> 1;
    }
    return ~crc;
  };
  std::vector<unsigned char> data(300);
  std::uint32_t x = 12345;
  for (auto& c : data) c = static_cast<unsigned char>((x = x * 1103515245u + 12345u) >> 16);
  for (std::size_t start = 0; start < 9; ++start)
    for (std::size_t n = 0; start + n <= data.size(); n += 1 + n / 8) {
      const std::uint32_t want = bitwise(data.data() + start, n, 0);
      ASSERT_EQ(crc32(data.data() + start, n), want) << "start " << start << ", length " << n;
      const std::size_t half = n / 3;
      ASSERT_EQ(crc32(data.data() + start + half, n - half, crc32(data.data() + start, half)), want);
    }
}

TEST(Mcap, LayoutMagicHeaderFooter) {
  TempDir d;
  const auto p = (d.path / "f.mcap").string();
  write_sample(p);
  const std::string b = read(p);
  ASSERT_GT(b.size(), 16u + 29u);
  EXPECT_EQ(b.compare(0, 8, std::string(kMagic, 8)), 0);
  EXPECT_EQ(b.compare(b.size() - 8, 8, std::string(kMagic, 8)), 0);
  EXPECT_EQ(static_cast<std::uint8_t>(b[8]), kHeader);
  // Header: profile "" and library "ncs-emulator": 4 + 4 + 12 bytes.
  EXPECT_EQ(u64_at(b, 9), 20u);
  // Footer: 20 bytes of content, 29 before the closing magic; summary_start points at a Schema record.
  const std::size_t footer = b.size() - 8 - 29;
  EXPECT_EQ(static_cast<std::uint8_t>(b[footer]), kFooter);
  EXPECT_EQ(u64_at(b, footer + 1), 20u);
  const auto summary_start = u64_at(b, footer + 9);
  ASSERT_LT(summary_start, footer);
  EXPECT_EQ(static_cast<std::uint8_t>(b[summary_start]), kSchema);
  // Summary offsets start with the Schema group.
  const auto offsets = u64_at(b, footer + 17);
  ASSERT_LT(offsets, footer);
  EXPECT_EQ(static_cast<std::uint8_t>(b[offsets]), kSummaryOffset);
  EXPECT_EQ(static_cast<std::uint8_t>(b[offsets + 9]), kSchema);
  EXPECT_EQ(u64_at(b, offsets + 10), summary_start);
}

TEST(Mcap, ScanReadsWhatWasWritten) {
  TempDir d;
  const auto p = (d.path / "f.mcap").string();
  write_sample(p);
  const ScanResult r = scan(p);
  EXPECT_TRUE(r.complete) << r.problem;
  EXPECT_EQ(r.chunks, 3u);
  EXPECT_EQ(r.bad_chunks, 0u);
  ASSERT_EQ(r.schemas.size(), 1u);
  EXPECT_EQ(r.schemas[0].name, "ncs::msg::Command");
  EXPECT_EQ(r.schemas[0].encoding, "omgidl");
  ASSERT_EQ(r.channels.size(), 2u);
  EXPECT_EQ(r.channels[1].topic, "ncs/b/command");
  EXPECT_EQ(r.channels[1].metadata.at("k"), "v");
  ASSERT_EQ(r.messages.size(), 300u);
  for (int i = 0; i < 300; ++i) {
    EXPECT_EQ(r.messages[i].data, "m" + std::to_string(i));
    EXPECT_EQ(r.messages[i].sequence, static_cast<std::uint32_t>(i));
    EXPECT_EQ(r.messages[i].log_time, 1000u + i);
    EXPECT_EQ(r.messages[i].publish_time, 500u + i);
    EXPECT_EQ(r.messages[i].channel_id, r.channels[i % 2].id);
  }
  ASSERT_EQ(r.attachments.size(), 1u);
  EXPECT_EQ(r.attachments[0].data, "hello");
  ASSERT_EQ(r.metadata.size(), 1u);
  EXPECT_EQ(r.metadata[0].entries.at("x"), "1");
}

// A file cut at any byte (kill -9 during a write): every chunk wholly before the cut is read, nothing else.
TEST(Mcap, CutShortKeepsEveryCompleteChunk) {
  TempDir d;
  const auto p = (d.path / "f.mcap").string();
  write_sample(p);
  const std::string b = read(p);
  std::size_t last = 0;
  bool saw_partial = false;
  for (std::size_t cut = 8; cut < b.size() - 1; cut += 37) {
    const ScanResult r = scan_bytes(b.substr(0, cut));
    EXPECT_FALSE(r.complete) << cut;
    EXPECT_EQ(r.messages.size() % 100, 0u) << cut;  // whole chunks only
    EXPECT_GE(r.messages.size(), last) << cut;      // never fewer for a longer prefix
    last = r.messages.size();
    saw_partial = saw_partial || (r.messages.size() > 0 && r.messages.size() < 300);
    for (std::size_t i = 0; i < r.messages.size(); ++i) EXPECT_EQ(r.messages[i].data, "m" + std::to_string(i));
  }
  EXPECT_TRUE(saw_partial);
  EXPECT_EQ(last, 300u);
}

// A flipped byte inside a chunk's records: the chunk's CRC refuses it, the other chunks are read.
TEST(Mcap, DamagedChunkIsRefusedByItsCrc) {
  TempDir d;
  const auto p = (d.path / "f.mcap").string();
  write_sample(p);
  std::string b = read(p);
  const auto at = b.find("m150");
  ASSERT_NE(at, std::string::npos);
  b[at + 1] = '9';  // "m950": still a well-formed record
  const ScanResult r = scan_bytes(b);
  EXPECT_FALSE(r.complete);
  EXPECT_EQ(r.bad_chunks, 1u);
  EXPECT_EQ(r.chunks, 2u);
  EXPECT_EQ(r.messages.size(), 200u);
  EXPECT_NE(r.problem.find("CRC"), std::string::npos) << r.problem;
}

TEST(Mcap, MergeSortsByLogTimeAndKeepsACopiedMessageOnce) {
  TempDir d;
  const auto f1 = (d.path / "a.mcap").string(), f2 = (d.path / "b.mcap").string();
  {
    Writer w(f1);
    const auto c = w.add_channel(w.add_schema("S", "omgidl", "x"), "t1", "cdr");
    for (int i = 0; i < 10; ++i) w.add_message(c, i, 2 * i, 0, "a", 1);
  }
  {
    Writer w(f2);
    const auto c = w.add_channel(w.add_schema("S", "omgidl", "x"), "t2", "cdr");
    for (int i = 0; i < 10; ++i) w.add_message(c, i, 2 * i + 1, 0, "b", 1);
    w.flush();  // cut short below: no summary
  }
  std::string cut = read(f2);
  write(f2, cut.substr(0, cut.size() - 40));
  const auto out = (d.path / "run.mcap").string();
  EXPECT_EQ(merge({{f1, f2}, {}, {}}, out), 20u);
  ScanResult r = scan(out);
  ASSERT_TRUE(r.complete) << r.problem;
  EXPECT_EQ(r.schemas.size(), 1u);  // one schema for both channels
  ASSERT_EQ(r.messages.size(), 20u);
  for (std::size_t i = 0; i < 20; ++i) EXPECT_EQ(r.messages[i].log_time, i);
  // Merging the merged file with a fragment it came from: no message twice.
  const auto out2 = (d.path / "run2.mcap").string();
  EXPECT_EQ(merge({{out, f1}, {{0, 0, "s.json", "application/json", "{}"}}, {}}, out2), 20u);
  r = scan(out2);
  EXPECT_TRUE(r.complete) << r.problem;
  ASSERT_EQ(r.attachments.size(), 1u);
}

TEST(Mcap, NotAnMcapFileIsAnError) {
  TempDir d;
  write(d.path / "x.mcap", "hello, world");
  EXPECT_THROW(scan((d.path / "x.mcap").string()), std::runtime_error);
}
