// Bus vs offline, the vcan way (label vcan: natively or in the test VM): the scenario of
// test_bus_vs_offline.cpp with rigdrived against `rigdrive-sim run --lockstep
// --hold-until-enabled` over real SocketCAN, at 20 ms, for pid and the recommended controller,
// compared with the offline run.
#include <gtest/gtest.h>

#include "bus_run.hpp"

using namespace rigdrive::test;
namespace fs = std::filesystem;

namespace {
class BusVsOfflineVcan : public ::testing::TestWithParam<bool> {};
}  // namespace

TEST_P(BusVsOfflineVcan, VcanGivesWhatOfflineGives) {
  const bool recommended = GetParam();
  const ControllerChoice ctl =
      recommended ? recommended_controller(RIGDRIVE_EXAMPLE_CONFIG) : ControllerChoice{"pid"};
  ASSERT_FALSE(ctl.name.empty()) << "no controller.name in " << RIGDRIVE_EXAMPLE_CONFIG;
  constexpr int64_t kPeriodUs = 20000;
  const std::string iface = env_or("RIGDRIVE_VCAN", "vcan0");
  const std::string dir = make_temp_dir("rigdrive-bus-vs-offline-vcan");
  ASSERT_FALSE(dir.empty());
  const json off = run_offline(RIGDRIVE_SIM_BIN, ctl, kPeriodUs, kPaperX0, dir);
  ASSERT_TRUE(off.is_object()) << "offline run failed";

  const json sim_cfg = {{"plant", {{"x0", kPaperX0}}}, {"hold_until_enabled", true}};
  std::ofstream(dir + "/sim.json") << sim_cfg.dump(2);
  Child sim({RIGDRIVE_SIM_BIN, "run", "--bus", iface, "--lockstep", "--period-us",
             std::to_string(kPeriodUs), "--rpdo-timeout-ms", "1000", "--config", dir + "/sim.json",
             "--fixed-layout"},
            dir + "/sim.log");
  // Both ends in lock-step (rigdrive-sim --lockstep, loop.lockstep): the rig's time is the SYNC
  // count, no period is skipped and every sample is waited for, so a starved guest changes how
  // long the run takes, not what it computes.
  json cfg = daemon_config(ctl, kPeriodUs, iface, dir, kPaperX0);
  cfg["loop"]["lockstep"] = true;
  const DaemonRun run = run_daemon_window(RIGDRIVED_BIN, cfg, dir, 240000);
  sim.signal(SIGTERM);
  (void)sim.wait_for(10000);
  ASSERT_TRUE(run.last_status.is_object()) << "metrics window never completed\n"
                                           << run.log << "\n--- sim ---\n"
                                           << sim.log_tail();
  ASSERT_TRUE(run.last_status["metrics"].value("complete", false))
      << "the run ended in " << run.last_status.value("state", "?") << ": "
      << run.last_status["fault"].dump() << "\n"
      << run.log;
  EXPECT_EQ(run.exit_code, 0) << run.log;
  ASSERT_TRUE(run.metrics.is_object()) << run.log;
  std::cout << "[ figures  ] " << ctl.name << " at " << kPeriodUs << " us: offline "
            << off["rms_speed_err_alpha"] << " rad/s, " << off["rms_rho_m"] << " m, "
            << off["rms_u"] << " N m | vcan " << run.metrics["rms_speed_err_alpha"] << " rad/s, "
            << run.metrics["rms_rho_m"] << " m, " << run.metrics["rms_u"] << " N m (missed periods "
            << run.last_status["timing"]["missed_periods"] << ", late cycles "
            << run.last_status["timing"]["late_starts"] << ", latest "
            << run.last_status["timing"]["wakeup_latency"]["max_us"] << " us, pdo missing "
            << run.last_status["estimator"].dump() << ", stale PDOs dropped "
            << run.last_status["bus"]["stale_pdos"] << ")\n";
  EXPECT_EQ(run.last_status["timing"]["missed_periods"], 0) << "a lock-step loop skips nothing";
  expect_agree(off, run.metrics, ctl.name + " over vcan at 20 ms");
  if (!HasFailure()) fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Controllers, BusVsOfflineVcan, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& i) {
                           return std::string(i.param ? "Recommended" : "Pid");
                         });
