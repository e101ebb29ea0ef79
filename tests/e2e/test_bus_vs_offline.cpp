// Bus vs offline, the two native ways: one scenario (the paper's initial state at the moment
// control starts, kWindowS of control, 2 s settle) run offline (`rigdrive-sim offline`) and by
// rigdrived over the embedded simulator bus, for pid and the recommended adaptive controller
// (controller.name/settings of config/rigdrive.json), at 20 ms and 1 ms. rms α̇ error, rms ρ and
// rms u agree within 1 % (or 0.1 mrad/s, 10 µm, 0.1 mN·m). The daemon runs in lock-step
// (loop.lockstep), so the criterion holds whatever the host's scheduling.
// The vcan way is test_bus_vs_offline_vcan.cpp.
#include <gtest/gtest.h>

#include <ostream>

#include "bus_run.hpp"

using namespace rigdrive::test;
namespace fs = std::filesystem;

namespace {
struct Case {
  bool recommended;  // else pid
  int64_t period_us;
};

void PrintTo(const Case& c, std::ostream* os) {
  *os << (c.recommended ? "recommended" : "pid") << " at " << c.period_us << " us";
}

class BusVsOffline : public ::testing::TestWithParam<Case> {};

std::string case_name(const ::testing::TestParamInfo<Case>& i) {
  return std::string(i.param.recommended ? "Recommended" : "Pid") + "_" +
         std::to_string(i.param.period_us) + "us";
}
}  // namespace

TEST_P(BusVsOffline, EmbeddedBusGivesWhatOfflineGives) {
  const Case c = GetParam();
  const ControllerChoice ctl =
      c.recommended ? recommended_controller(RIGDRIVE_EXAMPLE_CONFIG) : ControllerChoice{"pid"};
  ASSERT_FALSE(ctl.name.empty()) << "no controller.name in " << RIGDRIVE_EXAMPLE_CONFIG;
  const std::string dir = make_temp_dir("rigdrive-bus-vs-offline");
  ASSERT_FALSE(dir.empty());
  const json off = run_offline(RIGDRIVE_SIM_BIN, ctl, c.period_us, kPaperX0, dir);
  ASSERT_TRUE(off.is_object()) << "offline run failed";
  // loop.lockstep: no period is skipped and every sample is waited for, so the run is the
  // offline scenario whatever the host's scheduling (a loaded 2-core host stalls the loop past
  // whole periods); how late the cycles ran is measured and printed, not judged.
  json cfg = daemon_config(ctl, c.period_us, "sim", dir, kPaperX0);
  cfg["loop"]["lockstep"] = true;
  const DaemonRun run = run_daemon_window(RIGDRIVED_BIN, cfg, dir, 120000);
  ASSERT_TRUE(run.last_status.is_object()) << "metrics window never completed\n" << run.log;
  ASSERT_TRUE(run.last_status["metrics"].value("complete", false))
      << "the run ended in " << run.last_status.value("state", "?") << ": "
      << run.last_status["fault"].dump() << "\n"
      << run.log;
  EXPECT_EQ(run.exit_code, 0) << run.log;
  ASSERT_TRUE(run.metrics.is_object()) << run.log;
  std::cout << "[ figures  ] " << ctl.name << " at " << c.period_us << " us: offline "
            << off["rms_speed_err_alpha"] << " rad/s, " << off["rms_rho_m"] << " m, "
            << off["rms_u"] << " N m | embedded " << run.metrics["rms_speed_err_alpha"]
            << " rad/s, " << run.metrics["rms_rho_m"] << " m, " << run.metrics["rms_u"]
            << " N m (lock-step: late cycles " << run.last_status["timing"]["late_starts"]
            << ", latest " << run.last_status["timing"]["wakeup_latency"]["max_us"] << " us)\n";
  EXPECT_EQ(run.last_status["timing"]["missed_periods"], 0) << "a lock-step loop skips nothing";
  expect_agree(off, run.metrics, ctl.name + " at " + std::to_string(c.period_us) + " us");
  if (!HasFailure()) fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Periods, BusVsOffline,
                         ::testing::Values(Case{false, 20000}, Case{true, 20000}, Case{false, 1000},
                                           Case{true, 1000}),
                         case_name);

// A rig without a stator encoder (bus.signals encoder "none"): the embedded simulator has no
// encoder node, the loop neither awaits nor supervises one, and pid, which acts on the drive's
// alpha-dot alone, runs exactly as with the encoder: the same lock-step run, the same figures to
// the last digit, and still what offline gives.
TEST(BusWithoutStatorEncoder, PidRunsOnTheDrivesFeedbackAloneAsWithTheEncoder) {
  const ControllerChoice ctl{"pid"};
  constexpr int64_t kPeriodUs = 20000;
  const std::string dir = make_temp_dir("rigdrive-no-encoder");
  ASSERT_FALSE(dir.empty());
  const json off = run_offline(RIGDRIVE_SIM_BIN, ctl, kPeriodUs, kPaperX0, dir);
  ASSERT_TRUE(off.is_object()) << "offline run failed";
  json runs[2];
  for (const bool encoder : {true, false}) {
    json cfg = daemon_config(ctl, kPeriodUs, "sim", dir, kPaperX0);
    cfg["loop"]["lockstep"] = true;
    if (!encoder) cfg["bus"]["signals"] = {{"encoder", "none"}};
    const DaemonRun run = run_daemon_window(RIGDRIVED_BIN, cfg, dir, 120000);
    ASSERT_TRUE(run.last_status.is_object()) << "metrics window never completed\n" << run.log;
    ASSERT_TRUE(run.last_status["metrics"].value("complete", false))
        << "the run ended in " << run.last_status.value("state", "?") << ": "
        << run.last_status["fault"].dump() << "\n"
        << run.log;
    ASSERT_TRUE(run.metrics.is_object()) << run.log;
    EXPECT_EQ(run.last_status["timing"]["missed_periods"], 0);
    // Without the encoder theta and theta-dot are not measured, and status does not show them.
    EXPECT_EQ(run.last_status["x"][1].is_null(), !encoder) << run.last_status["x"].dump();
    EXPECT_EQ(run.last_status["x"][5].is_null(), !encoder);
    EXPECT_EQ(run.last_status["estimator"].contains("encoder_missing"), encoder);
    runs[encoder ? 0 : 1] = run.metrics;
    std::cout << "[ figures  ] pid at 20 ms " << (encoder ? "with" : "without")
              << " a stator encoder: " << run.metrics["rms_speed_err_alpha"] << " rad/s, "
              << run.metrics["rms_u"] << " N m\n";
  }
  for (const char* k : {"rms_speed_err_alpha", "rms_u", "rms_rho_m"})
    EXPECT_EQ(runs[0][k], runs[1][k]) << k;
  expect_agree(off, runs[1], "pid at 20 ms without a stator encoder");
  if (!HasFailure()) fs::remove_all(dir);
}
