// Any rig (issue 21, docs/rigs.md): the shipped controller (config/rigdrive.json) with its
// defaults, designed from each shipped rig file, tracks at the periods the rig names; a family
// of drawn rigs is either designed and tracks, or refused naming what limits it; 30 % model
// error; bad rig files exit 2 naming the file, the key and the value.

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "rig_tracking.hpp"

namespace fs = std::filesystem;
namespace rp = rigdrive::plant;
using rigdrive::test::kConfigDir;
using rigdrive::test::num;
using rigdrive::test::presets;
using rigdrive::test::shipped;
using rigdrive::test::track;
using rigdrive::test::Tracking;

// Item 4: on every shipped rig file, at the periods it names, from its initial state, no bit
// torque: the loop check passes, rms errors <= 3 % of the reference and <= pid's (with pid's own
// rig-derived defaults), <= 2 % of the periods at the torque limit, no impact.
TEST(Rigs, TheShippedControllerTracksOnEveryShippedRigFile) {
  // Every rig file shipped is in the list (a new one must say its periods here).
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(kConfigDir + "/rigs")) {
    if (e.path().extension() != ".json") continue;
    ++files;
    bool listed = false;
    for (const auto& p : presets()) listed = listed || e.path().filename() == p.file;
    for (const auto& p : rigdrive::test::tracking_not_met())
      listed = listed || e.path().filename() == p.file;
    EXPECT_TRUE(listed) << e.path() << " is shipped but not checked here";
  }
  EXPECT_EQ(files, presets().size() + rigdrive::test::tracking_not_met().size());
  for (const auto& p : presets()) {
    const std::string rig = kConfigDir + "/rigs/" + p.file;
    for (const double t : p.periods_s) {
      const Tracking c = track(rig, shipped(), t, p.duration_s);
      ASSERT_EQ(c.code, 0) << p.file << " at " << t << " s: " << c.err;
      const Tracking pid = track(rig, {"--controller", "pid"}, t, p.duration_s);
      std::printf(
          "[ figures  ] %-20s T %5.3f s: shipped alpha' %.3f %% theta' %.3f %% at limit "
          "%.2f %%; pid %s\n",
          p.file, t, 100 * c.alpha_err, 100 * c.theta_err, 100 * c.at_limit,
          pid.code == 0
              ? (num(100 * pid.alpha_err) + " % / " + num(100 * pid.theta_err) + " %").c_str()
              : "refused by its loop check");
      EXPECT_LE(c.alpha_err, 0.03) << p.file << " at " << t;
      EXPECT_LE(c.theta_err, 0.03) << p.file << " at " << t;
      EXPECT_LE(c.at_limit, 0.02) << p.file << " at " << t;
      EXPECT_EQ(c.impacts, 0) << p.file << " at " << t;
      if (pid.code == 0) {
        EXPECT_LE(c.alpha_err, pid.alpha_err) << p.file << " at " << t;
        EXPECT_LE(c.theta_err, pid.theta_err) << p.file << " at " << t;
      }
    }
  }
}

// Item 5: 100 rigs drawn log-uniformly over three decades of I1, I2 and K_tor around the paper's
// (torsion only, the torque limit scaled with the rig's torque scale (I1 + J) w_r w_t, the slew
// with w_t once more), the shipped controller at T = 20 ms. Each is either designed and tracks as
// in item 4, or refused naming the torsion mode and the longest period up to which it holds, and
// then designed at that period and tracks there. None is accepted and then fails.
TEST(Rigs, AFamilyOfAHundredRigsIsDesignedAndTracksOrIsRefusedByName) {
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> decade(-1.5, 1.5);
  const std::string dir =
      fs::temp_directory_path() / ("rigdrive-family-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const rigdrive::rig::Rig paper;
  const double w_paper = rigdrive::rig::torsion_mode_rad_s(paper);
  int held = 0, refused = 0;
  for (int i = 0; i < 100; ++i) {
    rigdrive::rig::Rig r;
    r.lateral = false;
    r.model.I1_kgm2 = paper.model.I1_kgm2 * std::pow(10.0, decade(rng));
    r.model.I2_kgm2 = paper.model.I2_kgm2 * std::pow(10.0, decade(rng));
    r.model.K_tor_nm_per_rad = paper.model.K_tor_nm_per_rad * std::pow(10.0, decade(rng));
    const double w = rigdrive::rig::torsion_mode_rad_s(r);
    const double inertia =
        rigdrive::rig::drive_inertia_kgm2(r) / rigdrive::rig::drive_inertia_kgm2(paper);
    r.torque_limit_nm = paper.torque_limit_nm * inertia * (w / w_paper);
    r.slew_limit_nm_per_s = paper.slew_limit_nm_per_s * inertia * (w / w_paper) * (w / w_paper);
    const std::string file = dir + "/rig" + std::to_string(i) + ".json";
    std::ofstream(file) << rigdrive::rig::to_json(r).dump(2);
    // 20 s of the paper's rig in this rig's own time: at least 20 s, more for a slow string.
    const double duration = 20.0 * std::max(1.0, w_paper / w);
    const std::string what = "rig " + std::to_string(i) + " (w_t " + num(w) + " rad/s, I1 " +
                             num(r.model.I1_kgm2) + ", I2 " + num(r.model.I2_kgm2) + ", K_tor " +
                             num(r.model.K_tor_nm_per_rad) + ")";
    auto tracks = [&](const Tracking& c, double period_s) {
      EXPECT_LE(c.alpha_err, 0.03) << what << " at " << period_s << " s";
      EXPECT_LE(c.theta_err, 0.03) << what << " at " << period_s << " s";
      EXPECT_LE(c.at_limit, 0.02) << what << " at " << period_s << " s";
    };
    const Tracking c = track(file, shipped(), 0.02, duration);
    if (c.code == 0) {
      ++held;
      tracks(c, 0.02);
      continue;
    }
    ++refused;
    ASSERT_EQ(c.code, 2) << what << ": " << c.err;
    EXPECT_NE(c.err.find("torsion mode w_t"), std::string::npos) << what << ": " << c.err;
    const std::string key = "every period up to T = ";
    const auto at = c.err.find(key);
    ASSERT_NE(at, std::string::npos) << what << ": no longest period named: " << c.err;
    const double longest_s = std::stod(c.err.substr(at + key.size())) * 1e-3;
    ASSERT_GT(longest_s, 0.0) << what << ": " << c.err;
    ASSERT_LT(longest_s, 0.02) << what << ": " << c.err;
    const Tracking again = track(file, shipped(), longest_s, duration);
    ASSERT_EQ(again.code, 0) << what << " refused at its own longest period: " << again.err;
    tracks(again, longest_s);
  }
  std::printf("[ figures  ] 100 drawn rigs at 20 ms: %d designed, %d refused\n", held, refused);
  // The draw spans rigs on both sides of the sampling rule at 20 ms: both paths are exercised.
  EXPECT_GT(held, 10);
  EXPECT_GT(refused, 10);
  fs::remove_all(dir);
}

// Item 6: the shipped controller designed from a rig file whose I1, I2, K_tor are each 30 % off
// the truth (all 8 sign combinations), on the paper and the field preset: it must hold (accepted,
// the run finishes); the errors with the adaptation and with it frozen are reported
// (docs/rigs.md says what they show).
TEST(Rigs, ThirtyPercentModelErrorHoldsWithAndWithoutTheAdaptation) {
  const std::string dir =
      fs::temp_directory_path() / ("rigdrive-error-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const auto& [preset, period, duration] :
       {std::tuple{"paper-lab.json", 0.005, 20.0}, std::tuple{"field-3km.json", 0.02, 120.0}}) {
    const std::string truth = kConfigDir + "/rigs/" + preset;
    rigdrive::rig::Rig r;
    ASSERT_FALSE(rigdrive::rig::load_rig_file(truth, r).has_value());
    double worst[2] = {0.0, 0.0};
    for (int signs = 0; signs < 8; ++signs) {
      rigdrive::rig::Rig believed = r;
      believed.model.I1_kgm2 *= (signs & 1) ? 1.3 : 0.7;
      believed.model.I2_kgm2 *= (signs & 2) ? 1.3 : 0.7;
      believed.model.K_tor_nm_per_rad *= (signs & 4) ? 1.3 : 0.7;
      const std::string file = dir + "/believed.json";
      std::ofstream(file) << rigdrive::rig::to_json(believed).dump(2);
      for (int frozen = 0; frozen < 2; ++frozen) {
        std::vector<std::string> extra{"--controller-rig", file};
        if (frozen)
          extra.insert(extra.end(),
                       {"--controller-set", "gamma_f=0", "--controller-set", "gamma_g=0"});
        const Tracking c = track(truth, shipped(), period, duration, extra);
        ASSERT_EQ(c.code, 0) << preset << " signs " << signs << ": " << c.err;
        EXPECT_TRUE(std::isfinite(c.alpha_err) && std::isfinite(c.theta_err));
        EXPECT_LE(c.alpha_err, 0.1) << preset << " signs " << signs << " frozen " << frozen;
        worst[frozen] = std::max(worst[frozen], std::max(c.alpha_err, c.theta_err));
      }
    }
    std::printf(
        "[ figures  ] %s at %g s, I1/I2/K_tor each +-30 %% (8 combinations): worst rms "
        "speed error %.3f %% adapting, %.3f %% with gamma_f = gamma_g = 0\n",
        preset, period, 100 * worst[0], 100 * worst[1]);
  }
  fs::remove_all(dir);
}

// Bad rig files: exit 2, the message names the file, the key and the value; nothing runs.
TEST(Rigs, BadRigFilesExitTwoNamingTheFileTheKeyAndTheValue) {
  const std::string dir =
      fs::temp_directory_path() / ("rigdrive-badrig-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  struct Case {
    const char* text;
    std::vector<const char*> needles;
  };
  const std::vector<Case> cases{
      {R"({"I1": "heavy"})", {"I1", "number"}},
      {R"({"I1": 0})", {"I1", "0"}},
      {R"({"I2": -1e-3})", {"I2", "-0.001"}},
      {R"({"K_tor": 0})", {"K_tor", "0"}},
      {R"({"K_tor": 1e999})", {"1e999"}},
      {R"({"I_1": 1})", {"I_1", "unknown"}},
      {R"({"torque_limit_nm": -5})", {"torque_limit_nm", "-5"}},
      {R"({"ref_speed_rad_s": 0})", {"ref_speed_rad_s", "0"}},
      {R"({"lateral": false, "m_b": 0.01})", {"m_b", "lateral: false"}},
      {R"({"lateral": "no"})", {"lateral", "true or false"}},
      {R"({"I1": 1, "I1": 2})", {"I1", "duplicate"}},
      {R"([1, 2])", {"object"}},
  };
  for (const auto& c : cases) {
    const std::string file = dir + "/bad.json";
    std::ofstream(file) << c.text;
    for (const char* option : {"--rig", "--controller-rig"}) {
      std::ostringstream out, err;
      const std::vector<std::string> args{option, file, "--controller", "pid", "--duration", "0.1"};
      EXPECT_EQ(rp::app::offline_command(args, out, err), 2) << c.text;
      EXPECT_NE(err.str().find(file), std::string::npos) << err.str();
      for (const char* n : c.needles)
        EXPECT_NE(err.str().find(n), std::string::npos) << c.text << " -> " << err.str();
      EXPECT_TRUE(out.str().empty()) << "ran anyway: " << out.str();
    }
  }
  std::ostringstream out, err;
  const std::vector<std::string> missing{"--rig", dir + "/missing.json"};
  EXPECT_EQ(rp::app::offline_command(missing, out, err), 2);
  EXPECT_NE(err.str().find("missing.json"), std::string::npos) << err.str();
  // A rig for which no design holds at the period: refused naming the torsion mode.
  std::ofstream(dir + "/stiff.json") << R"({"K_tor": 4690})";
  std::ostringstream o2, e2;
  const std::vector<std::string> stiff{
      "--rig",        dir + "/stiff.json", "--dt-control",     "0.02",
      "--controller", "afhinf-nominal",    "--controller-set", "period_s=0.02"};
  EXPECT_EQ(rp::app::offline_command(stiff, o2, e2), 2);
  EXPECT_NE(e2.str().find("torsion mode"), std::string::npos) << e2.str();
  // A whirl controller on a rig without lateral motion is refused by name.
  std::ostringstream o3, e3;
  const std::vector<std::string> whirl{"--rig",
                                       kConfigDir + "/rigs/field-3km.json",
                                       "--controller",
                                       "afhinf-nominal-whirl",
                                       "--dt-control",
                                       "0.02",
                                       "--controller-set",
                                       "period_s=0.02"};
  EXPECT_EQ(rp::app::offline_command(whirl, o3, e3), 2);
  EXPECT_NE(e3.str().find("lateral: false"), std::string::npos) << e3.str();
  fs::remove_all(dir);
}
