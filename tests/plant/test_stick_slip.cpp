// The stick-slip claims of docs/stick-slip.md on the shipped scenario (issue 14, item 5): the
// stiff pid stalls the bit; the shipped controller (config/rigdrive.json with its defaults,
// designed from the scenario's rig file) keeps it turning at 1 ms and 20 ms.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "shipped_controller.hpp"

namespace rp = rigdrive::plant;

namespace {

struct SimRun {
  int code = -1;
  std::string err;
  std::map<std::string, double> metrics;
};

// The offline command on the shipped scenario; metrics parsed from its "name value" lines.
SimRun scenario(const std::string& controller, const std::string& dt_s,
                const std::vector<std::string>& extra = {}) {
  const std::string file = std::string(RIGDRIVE_SCENARIO_DIR) + "/stick-slip.json";
  std::ostringstream out, err;
  SimRun r;
  std::vector<std::string> args{"--scenario", file, "--dt-control", dt_s,
                                "--controller-set", "period_s=" + dt_s};
  if (controller == "shipped") {
    // The controller config/rigdrive.json selects, with its settings and nothing else.
    const auto c = rigdrive::test::shipped_controller(std::string(RIGDRIVE_SCENARIO_DIR) +
                                                      "/../rigdrive.json");
    args.insert(args.end(), c.args.begin(), c.args.end());
  } else {
    args.insert(args.end(), {"--controller", controller});
  }
  args.insert(args.end(), extra.begin(), extra.end());
  r.code = rp::app::offline_command(args, out, err);
  r.err = err.str();
  std::istringstream in(out.str());
  std::string name;
  double value = 0.0;
  for (std::string line; std::getline(in, line);) {
    std::istringstream l(line);
    if (l >> name >> value) r.metrics[name] = value;
  }
  return r;
}

}  // namespace

TEST(StickSlipScenario, StiffPidStallsTheBitAt1ms) {
  const SimRun r = scenario("pid", "0.001");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(r.metrics.at("stick_slip_severity"), 0.8);
  EXPECT_GT(r.metrics.at("stuck_fraction"), 0.0);
}

TEST(StickSlipScenario, RecommendedControllerKeepsTheBitTurningAt1And20ms) {
  for (const char* dt : {"0.001", "0.02"}) {
    const SimRun r = scenario("shipped", dt);
    ASSERT_EQ(r.code, 0) << dt << ": " << r.err;
    EXPECT_LE(r.metrics.at("stick_slip_severity"), 0.2) << dt;
    EXPECT_EQ(r.metrics.at("stuck_fraction"), 0.0) << dt;
    EXPECT_LE(r.metrics.at("max_abs_u"), 0.1 + 1e-12) << dt;  // the same torque limit
    EXPECT_EQ(r.metrics.at("fault_periods"), 0.0) << dt;
  }
}

// The goal over uncertain bit parameters: a ±20 % Monte Carlo of mu_s, mu_c, gamma_b and the WOB
// (with its step), drawn here with its own generator and seed (not the draws the scenario's
// settings were chosen on, docs/stick-slip.md §7): never stuck, severity <= 0.2, at 1 and 20 ms.
TEST(StickSlipScenario, RecommendedControllerHoldsOverAMonteCarloOfTheBitParameters) {
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> factor(0.8, 1.2);
  const auto num = [](const char* name, double v) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s=%.9g", name, v);
    return std::string(buf);
  };
  double worst[2] = {0.0, 0.0};
  for (int draw = 0; draw < 8; ++draw) {
    const double mu_s = 0.8 * factor(rng);
    const double mu_c = std::min(0.5 * factor(rng), mu_s);
    const double gamma = 0.9 * factor(rng);
    const double wob = factor(rng);
    const std::vector<std::string> sets{"--set",    num("bit_mu_static", mu_s),
                                        "--set",    num("bit_mu_coulomb", mu_c),
                                        "--set",    num("bit_gamma_s_per_rad", gamma),
                                        "--set",    num("bit_wob_n", 5.0 * wob),
                                        "--set-at", num("10:bit_wob_n", 6.5 * wob)};
    for (int p = 0; p < 2; ++p) {
      const char* dt = p == 0 ? "0.001" : "0.02";
      const SimRun r = scenario("shipped", dt, sets);
      ASSERT_EQ(r.code, 0) << dt << ": " << r.err;
      const double sev = r.metrics.at("stick_slip_severity");
      worst[p] = std::max(worst[p], sev);
      EXPECT_LE(sev, 0.2) << "draw " << draw << " at " << dt << " s";
      EXPECT_EQ(r.metrics.at("stuck_fraction"), 0.0) << "draw " << draw << " at " << dt << " s";
    }
  }
  std::printf("[ figures  ] 8 draws: worst severity %.3f at 1 ms, %.3f at 20 ms\n", worst[0],
              worst[1]);
}

TEST(StickSlipScenario, BadTorsionSettingsExitTwoNamingTheKey) {
  const std::string file = std::string(RIGDRIVE_SCENARIO_DIR) + "/stick-slip.json";
  for (const auto& [name, set] : {std::pair{"pid-softspeed", "softspeed_impedance_scale=0"},
                                  std::pair{"afhinf-nominal-torsion", "torsion_gain_nms=-1"}}) {
    std::ostringstream out, err;
    const std::vector<std::string> args{"--scenario",       file, "--controller", name,
                                        "--controller-set", set};
    const int code = rp::app::offline_command(args, out, err);
    EXPECT_EQ(code, 2) << set;
    const std::string key = std::string(set).substr(0, std::string(set).find('='));
    EXPECT_NE(err.str().find(key), std::string::npos) << err.str();
  }
}
