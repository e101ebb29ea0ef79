// The real RT loop over the embedded simulator bus (rigdrived --bus sim): the simulator's nodes on
// their own thread, lock-step, 1 ms. Proves the loop still allocates nothing on its thread (the
// simulator thread beside it is not RT and is not counted), reaches RUNNING, tracks with pid, and
// stops cleanly.
#include <gtest/gtest.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>
#include <utility>

#include "alloc_counter.hpp"
#include "embedded_bus.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace rd = rigdrive::daemon;
namespace rc = rigdrive::control;
namespace rp = rigdrive::plant;

TEST(RtLoopEmbedded, OneMillisecondOverTheSimulatorAllocatesNothingOnTheRtThread) {
  rd::Config cfg;
  cfg.bus.interface = "sim";
  cfg.loop.period_ns = 1'000'000;
  cfg.loop.start_armed = true;
  cfg.rt.fifo_priority = 0;
  cfg.rt.lock_memory = false;
  cfg.faults.overrun_limit = 1'000'000;  // a loaded CI machine must not turn this into FAULT
  cfg.status.publish_hz = 1000;
  cfg.metrics.settle_s = 1.0;
  cfg.metrics.window_s = 2.0;
  rc::ControllerSettings s;
  s.period_s = 1e-3;
  std::string err;
  auto ctl = rc::make_controller("pid", s, &err);
  ASSERT_NE(ctl, nullptr) << err;
  rp::BusSimConfig sc;
  ASSERT_FALSE(rd::sim_config_from(cfg, sc).has_value());
  ASSERT_TRUE(sc.lockstep);

  rp::EmbeddedRig rig(sc);
  rig.start();
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig.master_bus(), *ctl);
  // With --record's ring on: the push is part of the RT path that must not allocate.
  auto ring = std::make_unique<rd::RecordRing>();
  loop.set_record_ring(ring.get());
  std::vector<rd::RecordSample> recorded;
  recorded.reserve(8000);

  rigdrive::test::g_marked_threads_only = true;
  long allocations = -1;
  rd::Snapshot end{};
  {
    rigdrive::test::CountAllocations count;
    std::thread rt([&] {
      rigdrive::test::t_counted = true;
      loop.run();
      rigdrive::test::t_counted = false;
    });
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    const auto drain = [&] {
      while (auto r = ring->try_pop()) recorded.push_back(*r);
    };
    while (loop.snapshot().running_cycles < 2200 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      drain();
    }
    (void)loop.post(rd::CommandKind::stop, 1);
    rt.join();
    allocations = count.stop();
    end = loop.snapshot();
    drain();
  }
  rigdrive::test::g_marked_threads_only = false;
  rig.stop();

  EXPECT_EQ(allocations, 0) << "the RT thread must not touch the heap over the embedded bus";
  EXPECT_EQ(end.state, rd::State::stopped);
  EXPECT_FALSE(rig.failed()) << rig.error();
  ASSERT_TRUE(end.metrics_complete) << end.running_cycles << " control steps";
  EXPECT_EQ(end.control.n_u, 2000u);      // exactly the 2 s window at 1 ms
  EXPECT_EQ(end.control.n_speed, 1000u);  // from settle_s = 1 s on
  const double rms_alpha = end.control.rms_speed_err_alpha();
  EXPECT_LT(rms_alpha, 0.1 * 0.5235987755982988) << "pid does not track over the embedded bus";
  EXPECT_EQ(end.latched, 0u);

  // Every cycle with an estimate recorded (all but the first few, before the first complete
  // sample set), in order, on the period grid (a loaded host may skip a period).
  EXPECT_EQ(loop.record_dropped(), 0u);
  const uint64_t cycles = loop.timing().cycles.load();
  ASSERT_LE(recorded.size(), cycles);
  ASSERT_GE(2 * recorded.size(), cycles);
  // No cycle missing between the first and the last row: the grid slots they span are the rows
  // plus the periods the loop skipped.
  const auto slots =
      static_cast<uint64_t>((recorded.back().t_ns - recorded.front().t_ns) / 1'000'000) + 1;
  EXPECT_GE(slots, recorded.size());
  EXPECT_LE(slots, recorded.size() + loop.timing().missed_periods.load());
  for (const auto& r : recorded) ASSERT_GT(r.x[0], 0.0) << "a row without a measured rho";
  for (std::size_t k = 1; k < recorded.size(); ++k) {
    ASSERT_GT(recorded[k].t_ns, recorded[k - 1].t_ns) << "cycle " << k;
    ASSERT_EQ(recorded[k].t_ns % 1'000'000, 0) << "cycle " << k << " off the grid";
  }
  EXPECT_EQ(recorded.back().state, rd::State::stopped);
  EXPECT_EQ(recorded.back().x, end.x);

  // The loop's own work (samples in -> RPDO out) is part of SYNC -> RPDO, recorded in the same
  // cycles: never longer, on average shorter by the wait for the simulator's PDOs.
  const rd::LoopTiming& t = loop.timing();
  ASSERT_GT(t.samples_to_rpdo.count(), 2000u);
  EXPECT_EQ(t.samples_to_rpdo.count(), t.sync_to_rpdo.count());
  EXPECT_LE(t.samples_to_rpdo.max_ns(), t.sync_to_rpdo.max_ns());
  EXPECT_LT(t.samples_to_rpdo.mean_ns(), t.sync_to_rpdo.mean_ns());
  EXPECT_GT(t.samples_to_rpdo.mean_ns(), 0.0);
}

namespace {
// A clock that wakes every `every`-th cycle `late_ns` after its deadline (a host that took the
// CPU away), and otherwise like the real one.
struct LateWakeClock {
  int every = 0;
  int64_t late_ns = 0;
  int calls = 0;
  static int64_t now(void*) { return rigdrive::hal::monotonic_now_ns(); }
  static void sleep(void* ctx, int64_t t_ns) {
    auto* c = static_cast<LateWakeClock*>(ctx);
    if (c->every > 0 && ++c->calls % c->every == 0) t_ns += c->late_ns;
    timespec ts{static_cast<time_t>(t_ns / 1'000'000'000), static_cast<long>(t_ns % 1'000'000'000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  }
};

struct LockstepRun {
  rd::Snapshot end;
  uint64_t missed = 0;
  uint64_t late_starts = 0;
};

// One lock-step run at 20 ms (overruns are rare even on a loaded host): 1 s of control; the end
// snapshot and the loop's overrun counters.
// A late start keeps lock-step runs identical, so the comparisons allow it wide (0.9 periods):
// only a host that stalls the loop for more than that can make them incomparable.
LockstepRun lockstep_run(const std::string& controller = "pid", LateWakeClock* late = nullptr,
                         double late_start_fraction = 0.9, bool lockstep_loop = false) {
  rd::Config cfg;
  cfg.bus.interface = "sim";
  cfg.loop.period_ns = 20'000'000;
  cfg.loop.start_armed = true;
  cfg.rt.fifo_priority = 0;
  cfg.rt.lock_memory = false;
  cfg.faults.overrun_limit = 1'000'000;
  cfg.status.publish_hz = 50;
  cfg.estimator.velocity_cutoff_hz = 10.0;  // below the 25 Hz Nyquist rate
  cfg.metrics.settle_s = 0.4;
  cfg.metrics.window_s = 1.0;
  cfg.loop.late_start_fraction = late_start_fraction;
  cfg.loop.lockstep = lockstep_loop;
  rc::ControllerSettings s;
  s.period_s = 20e-3;
  std::string err;
  auto ctl = rc::make_controller(controller, s, &err);
  EXPECT_NE(ctl, nullptr) << err;
  rp::BusSimConfig sc;
  EXPECT_FALSE(rd::sim_config_from(cfg, sc).has_value());
  rp::EmbeddedRig rig(sc);
  rig.start();
  rd::LoopClock clock;
  if (late != nullptr) clock = {&LateWakeClock::now, late, &LateWakeClock::sleep};
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig.master_bus(), *ctl, clock);
  std::thread rt([&] { loop.run(); });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!loop.snapshot().metrics_complete && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  (void)loop.post(rd::CommandKind::stop, 1);
  rt.join();
  rig.stop();
  return {loop.snapshot(), loop.timing().missed_periods.load(), loop.timing().late_starts.load()};
}
}  // namespace

// A run the host did not stall past a period (the precondition of comparing runs bit for bit,
// not the property under test): a loaded 2-core CI host starves the non-RT test threads now and
// then (seen: 4 periods of 20 ms skipped with ctest -j2), so up to 5 attempts.
template <typename Run>
LockstepRun first_unstalled(Run run) {
  LockstepRun r;
  for (int attempt = 0; attempt < 5; ++attempt) {
    r = run();
    if (r.missed == 0) break;
    std::cout << "[ retry    ] the host skipped " << r.missed << " periods: run " << attempt + 1
              << " not comparable\n";
  }
  return r;
}

// A lock-step loop on a lock-step rig is deterministic by construction: no period is skipped
// whatever the host does, so two runs give bit-identical metrics, with no retry.
TEST(RtLoopEmbedded, LockStepRunsRepeatExactly) {
  const LockstepRun run_a = lockstep_run("pid", nullptr, 0.9, true);
  const LockstepRun run_b = lockstep_run("pid", nullptr, 0.9, true);
  const rd::Snapshot& a = run_a.end;
  const rd::Snapshot& b = run_b.end;
  ASSERT_TRUE(a.metrics_complete && b.metrics_complete);
  EXPECT_EQ(run_a.missed + run_b.missed, 0u);
  EXPECT_EQ(a.control.n_u, 50u);
  EXPECT_GT(a.control.sum_e_alpha_dot_sq, 0.0);
  EXPECT_EQ(a.control.sum_e_alpha_dot_sq, b.control.sum_e_alpha_dot_sq);
  EXPECT_EQ(a.control.sum_u_sq, b.control.sum_u_sq);
  EXPECT_EQ(a.radial.sum_rho_sq, b.radial.sum_rho_sq);
  EXPECT_EQ(a.control.sum_du_dt_sq, b.control.sum_du_dt_sq);
}

TEST(AllocCounter, PerThreadModeCountsOnlyMarkedThreads) {
  // operator new, not malloc: under AddressSanitizer only the operator new family is counted
  // (without it, new is counted once more through the interposed malloc).
  rigdrive::test::g_marked_threads_only = true;
  auto count_in_thread = [](bool marked) {
    rigdrive::test::CountAllocations count;
    std::thread t([marked] {
      rigdrive::test::t_counted = marked;
      char* volatile p = new char[16];
      delete[] p;
      rigdrive::test::t_counted = false;
    });
    t.join();
    return count.stop();
  };
  const long in_marked = count_in_thread(true);
  const long in_unmarked = count_in_thread(false);
  rigdrive::test::g_marked_threads_only = false;
  EXPECT_GE(in_marked, 1);
  EXPECT_EQ(in_unmarked, 0);
}

// A cycle that wakes 1.1 periods late ends after the next deadline. Run late at once (within
// loop.late_start_fraction), that deadline is kept: the lock-step rig sees every
// period and the run equals an undisturbed one bit for bit. Skipped (fraction 0), the rig holds
// the torque over two periods and the run differs. The shipped law, 20 ms, 4 late wake-ups.
TEST(RtLoopEmbedded, ALateCycleRunLateKeepsThePeriodASkipHoldsTheTorqueTwice) {
  const auto ref = first_unstalled([] { return lockstep_run("afhinf-nominal"); });
  const auto kept = first_unstalled([] {
    LateWakeClock late{10, 22'000'000};
    return lockstep_run("afhinf-nominal", &late);
  });
  LateWakeClock late0{10, 22'000'000};
  const auto skipped = lockstep_run("afhinf-nominal", &late0, 0.0);
  ASSERT_TRUE(ref.end.metrics_complete && kept.end.metrics_complete &&
              skipped.end.metrics_complete);
  ASSERT_EQ(ref.missed, 0u) << "the host skipped periods: runs are not comparable";
  ASSERT_EQ(kept.missed, 0u) << "the host skipped periods: runs are not comparable";
  EXPECT_GE(kept.late_starts, 4u);
  EXPECT_EQ(kept.end.control.sum_e_alpha_dot_sq, ref.end.control.sum_e_alpha_dot_sq);
  EXPECT_EQ(kept.end.control.sum_u_sq, ref.end.control.sum_u_sq);
  EXPECT_EQ(kept.end.radial.sum_rho_sq, ref.end.radial.sum_rho_sq);
  EXPECT_EQ(skipped.late_starts, 0u);
  EXPECT_GE(skipped.missed, 4u);
  EXPECT_NE(skipped.end.control.sum_e_alpha_dot_sq, ref.end.control.sum_e_alpha_dot_sq);
}

// The host stalls a lock-step loop past several periods (every 10th wake-up 3.5 periods late,
// far beyond any late-start tolerance): every period still runs, late, and the run equals an
// undisturbed one bit for bit. The shipped law, 20 ms.
TEST(RtLoopEmbedded, ALockStepLoopStalledForPeriodsRunsEveryOneLateAndGivesTheSameRun) {
  const auto ref = lockstep_run("afhinf-nominal", nullptr, 0.0, true);
  LateWakeClock stall{10, 70'000'000};
  const auto stalled = lockstep_run("afhinf-nominal", &stall, 0.0, true);
  ASSERT_TRUE(ref.end.metrics_complete && stalled.end.metrics_complete);
  EXPECT_EQ(ref.missed, 0u);
  EXPECT_EQ(stalled.missed, 0u);
  EXPECT_GE(stalled.late_starts, 3u * 4u);  // each stall leaves >= 3 periods to run late
  EXPECT_EQ(stalled.end.control.n_u, ref.end.control.n_u);
  EXPECT_EQ(stalled.end.control.sum_e_alpha_dot_sq, ref.end.control.sum_e_alpha_dot_sq);
  EXPECT_EQ(stalled.end.control.sum_u_sq, ref.end.control.sum_u_sq);
  EXPECT_EQ(stalled.end.radial.sum_rho_sq, ref.end.radial.sum_rho_sq);
}

// The simulator thread's CPU as the kernel has it ("Cpus_allowed_list" of the thread named
// rd-sim), or "" when no such thread exists.
static std::string sim_thread_cpus() {
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream comm(task.path() / "comm");
    std::string name;
    std::getline(comm, name);
    if (name != "rd-sim") continue;
    std::ifstream status(task.path() / "status");
    for (std::string line; std::getline(status, line);) {
      if (line.starts_with("Cpus_allowed_list:")) {
        const auto v = line.find_first_not_of(" \t", line.find(':') + 1);
        return line.substr(v);
      }
    }
  }
  return "";
}

TEST(RigPlacement, InLockStepTheSimulatorSharesTheLoopsCpuOnePriorityAbove) {
  rd::Config cfg;
  cfg.bus.interface = "sim";
  cfg.rt.fifo_priority = 80;
  cfg.rt.cpu = 1;
  ASSERT_TRUE(cfg.bus.sim.lockstep);
  auto p = rd::rig_placement(cfg);
  EXPECT_EQ(p.fifo_priority, 81);
  EXPECT_EQ(p.cpu, 1);
  cfg.rt.fifo_priority = 99;  // there is nothing above 99: the same priority
  EXPECT_EQ(rd::rig_placement(cfg).fifo_priority, 99);
  cfg.rt.fifo_priority = 0;  // no RT loop: no RT simulator either, but the same CPU
  p = rd::rig_placement(cfg);
  EXPECT_EQ(p.fifo_priority, 0);
  EXPECT_EQ(p.cpu, 1);
  cfg.rt.fifo_priority = 80;
  cfg.bus.sim.lockstep = false;  // real time: the loop does not wait for it
  p = rd::rig_placement(cfg);
  EXPECT_EQ(p.fifo_priority, 0);
  EXPECT_EQ(p.cpu, -1);
}

TEST(RigPlacement, TheSimulatorThreadIsPinnedWhereAsked) {
  rp::BusSimConfig sc;
  rd::Config cfg;
  cfg.bus.interface = "sim";
  ASSERT_FALSE(rd::sim_config_from(cfg, sc).has_value());
  rp::EmbeddedRig rig(sc);
  rp::EmbeddedRig::Placement where;
  where.cpu = 0;  // every machine has CPU 0; pinning needs no privilege
  const auto placed = rig.start(where);
  EXPECT_TRUE(placed.cpu_applied);
  EXPECT_FALSE(placed.fifo_applied);  // not asked
  EXPECT_EQ(sim_thread_cpus(), "0");
  rig.stop();
  EXPECT_FALSE(rig.failed()) << rig.error();
}
