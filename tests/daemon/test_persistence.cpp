// Θ persistence: exact round trip, atomic replace, and every bad file reported and set aside.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "rigdrive/daemon/persistence.hpp"

namespace rd = rigdrive::daemon;
namespace fs = std::filesystem;

namespace {
class Persistence : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = ::testing::TempDir() + "/rigdrive-persist-XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir = tmpl;
  }
  void TearDown() override { fs::remove_all(dir); }
  rd::ThetaRecord record() const {
    rd::ThetaRecord r{"afhinf", 100, 4, {}, {}};
    for (int i = 0; i < 400; ++i) {
      r.theta_f.push_back(0.03 + 1e-7 * i + 1.0 / 3.0);
      r.theta_g.push_back(-0.01 * i + 1e-300);
    }
    return r;
  }
  std::string file() const { return dir + "/theta.json"; }
  std::size_t set_aside_count() const {
    std::size_t n = 0;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().filename().string().rfind("theta.json.bad-", 0) == 0) ++n;
    return n;
  }
  std::string dir;
};
}  // namespace

TEST_F(Persistence, MissingFileIsAFirstStart) {
  const auto r = rd::load_theta(dir, "afhinf", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::missing);
}

TEST_F(Persistence, RoundTripIsBitExactAndReplacesAtomically) {
  auto rec = record();
  ASSERT_EQ(rd::save_theta(dir, rec), std::nullopt);
  rec.theta_f[0] = 42.0;  // second save replaces the first
  ASSERT_EQ(rd::save_theta(dir, rec), std::nullopt);
  EXPECT_FALSE(fs::exists(file() + ".tmp"));
  const auto r = rd::load_theta(dir, "afhinf", 100, 4);
  ASSERT_EQ(r.status, rd::LoadStatus::loaded) << r.message;
  EXPECT_EQ(r.record.theta_f, rec.theta_f);
  EXPECT_EQ(r.record.theta_g, rec.theta_g);
}

TEST_F(Persistence, TruncatedFileIsCorruptAndSetAside) {
  ASSERT_EQ(rd::save_theta(dir, record()), std::nullopt);
  fs::resize_file(file(), fs::file_size(file()) / 2);
  const auto r = rd::load_theta(dir, "afhinf", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::corrupt);
  EXPECT_FALSE(r.message.empty());
  EXPECT_FALSE(fs::exists(file()));
  EXPECT_EQ(set_aside_count(), 1u);
  EXPECT_EQ(rd::load_theta(dir, "afhinf", 100, 4).status, rd::LoadStatus::missing);
}

TEST_F(Persistence, FlippedDigitFailsTheChecksum) {
  ASSERT_EQ(rd::save_theta(dir, record()), std::nullopt);
  std::string text;
  {
    std::ifstream in(file());
    std::getline(in, text);
  }
  const auto pos = text.find("0.3633");  // a digit inside theta_f[0] = 0.3633...
  ASSERT_NE(pos, std::string::npos);
  text[pos + 5] = text[pos + 5] == '9' ? '8' : '9';
  std::ofstream(file()) << text;
  const auto r = rd::load_theta(dir, "afhinf", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::corrupt);
  EXPECT_NE(r.message.find("checksum"), std::string::npos) << r.message;
}

TEST_F(Persistence, OtherShapeOrControllerIsIncompatible) {
  ASSERT_EQ(rd::save_theta(dir, record()), std::nullopt);
  auto r = rd::load_theta(dir, "afhinf", 50, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::incompatible);
  EXPECT_EQ(set_aside_count(), 1u);
  ASSERT_EQ(rd::save_theta(dir, record()), std::nullopt);
  r = rd::load_theta(dir, "afhinf-literal", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::incompatible);
}

TEST_F(Persistence, OtherVersionIsIncompatible) {
  std::ofstream(file()) << R"({"format":"rigdrive-theta","version":99})";
  const auto r = rd::load_theta(dir, "afhinf", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::incompatible);
  EXPECT_NE(r.message.find("version 99"), std::string::npos);
}

TEST_F(Persistence, GarbageIsCorrupt) {
  std::ofstream(file()) << "\x01\x02 not json";
  EXPECT_EQ(rd::load_theta(dir, "afhinf", 100, 4).status, rd::LoadStatus::corrupt);
  std::ofstream(file()) << R"({"format":"rigdrive-theta","version":1,"controller":"afhinf"})";
  EXPECT_EQ(rd::load_theta(dir, "afhinf", 100, 4).status, rd::LoadStatus::corrupt);
}

TEST_F(Persistence, UnwritableDirectoryIsAnErrorNotACrash) {
  const auto err = rd::save_theta(dir + "/does/not/exist", record());
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("cannot create"), std::string::npos) << *err;
}

// Hostile text: the loader's checks on text (parse_theta is what load_theta runs on the file).
TEST_F(Persistence, HostileTextIsCorruptNeverAThrow) {
  const char* const texts[] = {
      "",
      "{",
      "[]",
      "null",
      "\xff",
      R"({"format":"rigdrive-theta","format":"rigdrive-theta"})",
      R"({"format":"rigdrive-theta","version":"1"})",
      R"({"format":"rigdrive-theta","version":1e400})",
      R"({"format":"rigdrive-theta","version":1,"controller":"afhinf","rules":4294967396,
          "outputs":4,"theta_f":[],"theta_g":[],"checksum":""})",
      R"({"format":"rigdrive-theta","version":1,"controller":"afhinf","rules":-1,"outputs":-4,
          "theta_f":[],"theta_g":[],"checksum":""})",
      R"({"format":"rigdrive-theta","version":1,"controller":"afhinf","rules":1,"outputs":1,
          "theta_f":["x"],"theta_g":[1],"checksum":""})",
      R"({"format":7})",
  };
  for (const char* t : texts) {
    rd::LoadResult r;
    EXPECT_NO_THROW(r = rd::parse_theta(t, "afhinf", 100, 4)) << t;
    EXPECT_EQ(r.status, rd::LoadStatus::corrupt) << t;
    EXPECT_FALSE(r.message.empty()) << t;
  }
  // A duplicate key names itself.
  const rd::LoadResult d =
      rd::parse_theta(R"({"format":"rigdrive-theta","version":1,"version":1})", "afhinf", 100, 4);
  EXPECT_NE(d.message.find("version: duplicate key"), std::string::npos) << d.message;
}

TEST_F(Persistence, DuplicateKeyInAFileIsSetAside) {
  ASSERT_FALSE(rd::save_theta(dir, record()));
  std::string text;
  {
    std::ifstream in(file());
    std::getline(in, text);
  }
  // Append a second "rules" (a valid value: without the duplicate check it would load).
  text.insert(text.size() - 1, ",\"rules\":100");
  std::ofstream(file(), std::ios::trunc) << text << "\n";
  const rd::LoadResult r = rd::load_theta(dir, "afhinf", 100, 4);
  EXPECT_EQ(r.status, rd::LoadStatus::corrupt);
  EXPECT_NE(r.message.find("duplicate key"), std::string::npos) << r.message;
  EXPECT_EQ(set_aside_count(), 1u);
}
