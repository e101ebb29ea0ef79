// The stick-slip claims of docs/stick-slip.md on the shipped scenario (issue 14, item 5): the
// stiff pid stalls the bit; the recommended controller keeps it turning at 1 ms and 20 ms.

#include <gtest/gtest.h>

#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"

namespace rp = rigdrive::plant;

namespace {

struct SimRun {
  int code = -1;
  std::string err;
  std::map<std::string, double> metrics;
};

// The offline command on the shipped scenario; metrics parsed from its "name value" lines.
SimRun scenario(const std::string& controller, const std::string& dt_s) {
  const std::string file = std::string(RIGDRIVE_SCENARIO_DIR) + "/stick-slip.json";
  std::ostringstream out, err;
  SimRun r;
  const std::vector<std::string> args{"--scenario", file,           "--controller",
                                      controller,   "--dt-control", dt_s};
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
    const SimRun r = scenario("afhinf-nominal-torsion", dt);
    ASSERT_EQ(r.code, 0) << dt << ": " << r.err;
    EXPECT_LE(r.metrics.at("stick_slip_severity"), 0.2) << dt;
    EXPECT_EQ(r.metrics.at("stuck_fraction"), 0.0) << dt;
    EXPECT_LE(r.metrics.at("max_abs_u"), 0.1 + 1e-12) << dt;  // the same torque limit
    EXPECT_EQ(r.metrics.at("fault_periods"), 0.0) << dt;
  }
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
