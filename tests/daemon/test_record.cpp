// rigdrived --record: the row format (exact round trip, offline's columns), the writer (errors
// named, never thrown), and the RT side's ring (a full ring drops and counts).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "rigdrive/daemon/record.hpp"

namespace rd = rigdrive::daemon;

namespace {
std::vector<std::string> fields(std::string_view row) {
  std::vector<std::string> out;
  std::string f;
  std::istringstream in{std::string(row)};
  while (std::getline(in, f, ',')) out.push_back(f);
  return out;
}

rd::RecordSample sample(int64_t k) {
  rd::RecordSample s;
  s.t_ns = k * 1'000'000;
  for (std::size_t i = 0; i < s.x.size(); ++i)
    s.x[i] = (static_cast<double>(k) + 0.1) / 3.0 * static_cast<double>(i + 1) * (i % 2 ? -1 : 1);
  s.torque_nm = 0.0123456789012345 * static_cast<double>(k % 7 - 3);
  s.state = k % 2 ? rd::State::running : rd::State::disarmed;
  return s;
}
}  // namespace

TEST(Record, RowReadsBackBitExactWithTheHeadersColumns) {
  const auto header =
      fields(std::string(rd::record_csv_header().substr(0, rd::record_csv_header().size() - 1)));
  ASSERT_EQ(header.size(), 11u);
  EXPECT_EQ(header.front(), "t");
  EXPECT_EQ(header[9], "u");
  EXPECT_EQ(header.back(), "state");
  std::array<char, rd::kRecordRowMax> buf{};
  for (int64_t k : {0LL, 1LL, 17LL, 123456789LL}) {
    rd::RecordSample s = sample(k);
    s.x[0] = std::numeric_limits<double>::denorm_min();
    s.x[7] = -std::numeric_limits<double>::max();
    const std::size_t n = rd::format_record_row(s, buf.data(), buf.size());
    ASSERT_GT(n, 0u);
    ASSERT_EQ(buf[n - 1], '\n');
    const auto f = fields(std::string_view(buf.data(), n - 1));
    ASSERT_EQ(f.size(), header.size());
    EXPECT_EQ(std::strtod(f[0].c_str(), nullptr), static_cast<double>(s.t_ns) / 1e9);
    for (std::size_t i = 0; i < 8; ++i)
      EXPECT_EQ(std::strtod(f[i + 1].c_str(), nullptr), s.x[i]) << header[i + 1];
    EXPECT_EQ(std::strtod(f[9].c_str(), nullptr), s.torque_nm);
    EXPECT_EQ(f[10], k % 2 ? "RUNNING" : "DISARMED");
  }
}

TEST(Record, TooSmallABufferIsRefusedNotOverrun) {
  const rd::RecordSample s = sample(5);
  std::array<char, rd::kRecordRowMax> full{};
  const std::size_t n = rd::format_record_row(s, full.data(), full.size());
  ASSERT_GT(n, 10u);
  std::vector<char> small(n - 1, '#');
  small.push_back('!');  // canary just past the allowed size
  EXPECT_EQ(rd::format_record_row(s, small.data(), n - 1), 0u);
  EXPECT_EQ(small.back(), '!');
  EXPECT_EQ(rd::format_record_row(s, full.data(), n), n);  // exactly enough is enough
}

TEST(Record, WriterDrainsTheRingIntoTheFileInOrder) {
  const std::string path = ::testing::TempDir() + "/record-" + std::to_string(::getpid()) + ".csv";
  auto ring = std::make_unique<rd::RecordRing>();
  rd::RecordWriter w;
  ASSERT_TRUE(w.open(path)) << w.error();
  for (int64_t k = 0; k < 100; ++k) ASSERT_TRUE(ring->try_push(sample(k)));
  EXPECT_EQ(w.drain(*ring), 100u);
  for (int64_t k = 100; k < 150; ++k) ASSERT_TRUE(ring->try_push(sample(k)));
  EXPECT_EQ(w.drain(*ring), 50u);
  EXPECT_EQ(ring->size(), 0u);
  ASSERT_TRUE(w.close()) << w.error();
  EXPECT_EQ(w.rows(), 150u);

  std::ifstream in(path);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line + "\n", rd::record_csv_header());
  int64_t k = 0;
  while (std::getline(in, line)) {
    const auto f = fields(line);
    ASSERT_EQ(f.size(), 11u) << line;
    EXPECT_EQ(std::strtod(f[0].c_str(), nullptr), static_cast<double>(k) / 1e3) << line;
    ++k;
  }
  EXPECT_EQ(k, 150);
  std::filesystem::remove(path);
}

TEST(Record, FullRingRefusesTheNextSample) {
  auto ring = std::make_unique<rd::RecordRing>();
  for (std::size_t k = 0; k < rd::RecordRing::capacity(); ++k)
    ASSERT_TRUE(ring->try_push(sample(static_cast<int64_t>(k))));
  EXPECT_FALSE(ring->try_push(sample(-1)));  // the loop counts this as dropped
}

TEST(Record, ErrorsNameTheFileAndAreNotThrown) {
  rd::RecordWriter missing;
  EXPECT_FALSE(missing.open("/nonexistent-dir/run.csv"));
  EXPECT_NE(missing.error().find("/nonexistent-dir/run.csv"), std::string::npos) << missing.error();
  EXPECT_NE(missing.error().find("No such file"), std::string::npos) << missing.error();

  // A full disk: the write (or the flush at close) fails, the ring is still emptied.
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  rd::RecordWriter full;
  (void)full.open("/dev/full");  // the header may sit in the stdio buffer
  auto ring = std::make_unique<rd::RecordRing>();
  for (int64_t k = 0; k < 1000; ++k) ASSERT_TRUE(ring->try_push(sample(k)));
  (void)full.drain(*ring);
  EXPECT_EQ(ring->size(), 0u);
  EXPECT_FALSE(full.close());
  EXPECT_TRUE(full.failed());
  EXPECT_NE(full.error().find("/dev/full"), std::string::npos) << full.error();
}
