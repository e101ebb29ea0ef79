// The RT loop over a scripted rig: start-up to RUNNING, the node-loss fault with zero torque and
// quick stop, reset, disarm/arm, orderly stop, the SDO relay (refused while RUNNING, relayed in
// FAULT) -- with a counting allocator proving that none of it allocates once the loop is built.
// Plus the threaded run() with commands and the Θ hand-off.
#include <gtest/gtest.h>
#include <pthread.h>

#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/daemon/rt_settings.hpp"
#include "scripted_rig.hpp"

namespace rd = rigdrive::daemon;
namespace rc = rigdrive::control;
namespace cia = rigdrive::hal::cia402;
using rigdrive::test::ScriptedRig;

namespace {
constexpr int64_t kPeriod = 1'000'000;

rd::Config test_config() {
  rd::Config c;
  c.loop.period_ns = kPeriod;
  c.loop.start_armed = true;
  c.faults.pdo_missing_cycles = 5;
  c.faults.heartbeat_timeout_ms = 200;
  c.status.publish_hz = 1000;  // publish every cycle: the test reads each state
  return c;
}

std::unique_ptr<rc::Controller> make_afhinf() {
  rc::ControllerSettings s;
  s.period_s = 1e-3;
  std::string err;
  auto c = rc::make_controller("afhinf-nominal", s, &err);
  EXPECT_NE(c, nullptr) << err;
  return c;
}

int64_t rig_now(void* ctx) {
  return static_cast<ScriptedRig*>(ctx)->now_ns();
}
void rig_sleep(void* ctx, int64_t t) {
  auto* rig = static_cast<ScriptedRig*>(ctx);
  if (t > rig->now_ns()) rig->set_now(t);
}

// Runs cycles on the manual clock until `pred` holds or n cycles pass; returns cycles used.
template <typename Pred>
int cycles_until(rd::RtLoop& loop, ScriptedRig& rig, int64_t& deadline, int n, Pred pred) {
  for (int i = 1; i <= n; ++i) {
    rig.set_now(deadline);
    loop.run_cycle(deadline);
    deadline += kPeriod;
    if (pred()) return i;
  }
  return -1;
}
}  // namespace

TEST(RtLoop, FullScenarioAllocatesNothing) {
  ScriptedRig rig;
  auto ctl = make_afhinf();
  ASSERT_NE(ctl, nullptr);
  rd::RtLoop loop(rd::rt_loop_params(test_config()), rig, *ctl,
                  rd::LoopClock{&rig_now, &rig, &rig_sleep});
  int64_t deadline = rig.now_ns();
  auto state = [&] { return loop.snapshot().state; };

  // Results gathered under counting; checked afterwards (gtest output allocates).
  int to_running = -1, to_fault = -1, back_running = -1, to_disarmed = -1, rearmed = -1,
      to_stopped = -1, reset_refused_state = -1;
  rd::Snapshot in_running{}, in_fault{}, after_stop{};
  double target_in_fault = 1.0;
  uint16_t cw_in_fault = 0;
  uint64_t sdo_refused_running = 0, sdo_sent_running = 0, sdo_at_rig_running = 0;
  uint64_t sdo_sent_fault = 0, sdo_at_rig_fault = 0;
  bool sdo_answer_relayed = false;
  long allocations = 0;
  rig.set_sdo_answers(true);
  const rigdrive::hal::CanFrame sdo_request{0x610, 8, 0, {0x40, 0x60, 0x60, 0, 0, 0, 0, 0}, 0};
  {
    rigdrive::test::CountAllocations count;
    to_running =
        cycles_until(loop, rig, deadline, 3000, [&] { return state() == rd::State::running; });
    cycles_until(loop, rig, deadline, 500, [] { return false; });  // 0.5 s of control
    in_running = loop.snapshot();
    // The SDO relay while RUNNING: the request is dropped, never sent.
    ASSERT_TRUE(loop.sdo_relay().acquire());
    (void)loop.sdo_relay().post(sdo_request, 0x590);
    cycles_until(loop, rig, deadline, 2, [] { return false; });
    sdo_refused_running = loop.sdo_refused();
    sdo_sent_running = loop.sdo_sent();
    sdo_at_rig_running = rig.sdo_requests();
    loop.sdo_relay().release();

    rig.kill();  // silence, like kill -9 of the simulator
    to_fault = cycles_until(loop, rig, deadline, 50, [&] { return state() == rd::State::fault; });
    in_fault = loop.snapshot();
    target_in_fault = rig.last_target_nm();
    cw_in_fault = in_fault.controlword;

    // Reset while the nodes are still silent: refused (heartbeat cause active).
    cycles_until(loop, rig, deadline, 300, [] { return false; });
    loop.post(rd::CommandKind::reset, 1);
    cycles_until(loop, rig, deadline, 2, [] { return false; });
    reset_refused_state = static_cast<int>(loop.ack_result());

    rig.boot();                                                   // the simulator restarts
    cycles_until(loop, rig, deadline, 60, [] { return false; });  // heartbeats again
    // The SDO relay in FAULT (commissioning a node that failed): sent, the answer handed back.
    ASSERT_TRUE(loop.sdo_relay().acquire());
    (void)loop.sdo_relay().post(sdo_request, 0x590);
    cycles_until(loop, rig, deadline, 2, [] { return false; });
    sdo_sent_fault = loop.sdo_sent();
    sdo_at_rig_fault = rig.sdo_requests();
    const auto answer = loop.sdo_relay().pop_response();
    sdo_answer_relayed = answer && answer->id == 0x590 && answer->data[0] == 0x60;
    loop.sdo_relay().release();
    loop.post(rd::CommandKind::reset, 2);
    back_running =
        cycles_until(loop, rig, deadline, 3000, [&] { return state() == rd::State::running; });

    loop.post(rd::CommandKind::disarm, 3);
    to_disarmed =
        cycles_until(loop, rig, deadline, 100, [&] { return state() == rd::State::disarmed; });
    loop.post(rd::CommandKind::arm, 4);
    rearmed =
        cycles_until(loop, rig, deadline, 3000, [&] { return state() == rd::State::running; });
    cycles_until(loop, rig, deadline, 200, [] { return false; });

    loop.post(rd::CommandKind::stop, 5);
    to_stopped =
        cycles_until(loop, rig, deadline, 5000, [&] { return state() == rd::State::stopped; });
    after_stop = loop.snapshot();
    allocations = count.stop();
  }

  EXPECT_EQ(allocations, 0) << "the running loop must not touch the heap";
  EXPECT_GT(to_running, 0) << "never reached RUNNING";
  EXPECT_GT(in_running.running_cycles, 400u);
  for (double v : in_running.x) EXPECT_TRUE(std::isfinite(v));
  EXPECT_NEAR(in_running.x[0], 0.019, 1e-4);
  EXPECT_LE(std::abs(in_running.torque_nm), 0.1);

  ASSERT_GT(to_fault, 0) << "silence must fault";
  EXPECT_LE(in_fault.fault_after_cycles, 10);
  EXPECT_TRUE(in_fault.first_cause & rd::kFaultPdoMissing) << rd::fault_names(in_fault.first_cause);
  EXPECT_EQ(in_fault.torque_nm, 0.0);
  EXPECT_EQ(target_in_fault, 0.0) << "the RPDO of the fault cycle carries zero torque";
  EXPECT_EQ(cw_in_fault, cia::kCwQuickStop) << "and a quick stop";

  EXPECT_EQ(sdo_refused_running, 1u) << "a relayed SDO request while RUNNING must be dropped";
  EXPECT_EQ(sdo_sent_running, 0u);
  EXPECT_EQ(sdo_at_rig_running, 0u) << "an SDO frame reached the bus while RUNNING";
  EXPECT_EQ(sdo_sent_fault, 1u);
  EXPECT_EQ(sdo_at_rig_fault, 1u);
  EXPECT_TRUE(sdo_answer_relayed) << "the node's answer was not handed back";

  EXPECT_EQ(reset_refused_state, static_cast<int>(rd::CommandReply::rejected_cause_active));
  EXPECT_GT(back_running, 0) << "reset after the nodes came back must recover";
  EXPECT_GT(to_disarmed, 0);
  EXPECT_GT(rearmed, 0);
  EXPECT_GT(to_stopped, 0);
  EXPECT_EQ(after_stop.torque_nm, 0.0);
  EXPECT_EQ(rig.drive().state(), cia::State::switch_on_disabled);
  EXPECT_EQ(loop.timing().cycles.load(), after_stop.cycle);
}

TEST(RtLoop, OtherFaultsStopTheDriveInTheSameCycle) {
  struct Case {
    const char* name;
    void (*inject)(ScriptedRig&);
    rd::FaultMask expect;
  };
  const Case cases[] = {
      {"bus_off", [](ScriptedRig& r) { r.set_bus_off(true); }, rd::kFaultBusOff},
      {"sensor range", [](ScriptedRig& r) { r.set_nan_probe(true); }, rd::kFaultSensorRange},
  };
  for (const auto& c : cases) {
    ScriptedRig rig;
    auto ctl = make_afhinf();
    rd::RtLoop loop(rd::rt_loop_params(test_config()), rig, *ctl,
                    rd::LoopClock{&rig_now, &rig, &rig_sleep});
    int64_t deadline = rig.now_ns();
    ASSERT_GT(cycles_until(loop, rig, deadline, 3000,
                           [&] { return loop.snapshot().state == rd::State::running; }),
              0);
    c.inject(rig);
    ASSERT_EQ(cycles_until(loop, rig, deadline, 1,
                           [&] { return loop.snapshot().state == rd::State::fault; }),
              1)
        << c.name;
    EXPECT_TRUE(loop.snapshot().first_cause & c.expect) << c.name;
    EXPECT_EQ(rig.last_target_nm(), 0.0) << c.name;
  }
}

// sensor_out_of_range is about what the probes measure. A rotor centre moving out fast, then a
// probe gap shorter than pdo_missing_cycles: the estimator's extrapolation passes rho_max but no
// range fault; the next measured radius inside the limit keeps RUNNING, one beyond it faults in
// its own cycle with zero torque.
TEST(RtLoop, TheRangeCheckJudgesMeasuredRadiiNotPredictions) {
  ScriptedRig rig;
  auto ctl = make_afhinf();
  auto cfg = test_config();
  cfg.limits.rho_max_m = 0.025;
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, &rig_sleep});
  int64_t deadline = rig.now_ns();
  const auto running = [&] { return loop.snapshot().state == rd::State::running; };
  const auto not_running = [&] { return loop.snapshot().state != rd::State::running; };
  ASSERT_GT(cycles_until(loop, rig, deadline, 3000, running), 0);
  // 0.3 m/s outwards for 17 ms: 19 mm -> 24.1 mm, inside the limit, the observer sees the speed.
  double rho = 0.019;
  for (int i = 0; i < 17; ++i) {
    rho += 0.3e-3;
    rig.set_probe_rho(rho);
    ASSERT_EQ(cycles_until(loop, rig, deadline, 1, not_running), -1) << "rho " << rho;
  }
  // 4 silent cycles (limit 5): the prediction runs on to ~25.3 mm + what the model adds.
  rig.set_probe_silent(true);
  double predicted_max = 0.0;
  for (int i = 0; i < cfg.faults.pdo_missing_cycles - 1; ++i) {
    ASSERT_EQ(cycles_until(loop, rig, deadline, 1, not_running), -1)
        << "a predicted radius is not a sensor fault: "
        << rd::fault_names(loop.snapshot().first_cause);
    predicted_max = std::max(predicted_max, loop.snapshot().x[0]);
  }
  EXPECT_GT(predicted_max, cfg.limits.rho_max_m) << "the scenario must extrapolate past the limit";
  rig.set_probe_silent(false);
  rig.set_probe_rho(0.0245);
  ASSERT_EQ(cycles_until(loop, rig, deadline, 20, not_running), -1)
      << rd::fault_names(loop.snapshot().first_cause);
  rig.set_probe_rho(0.026);
  ASSERT_EQ(cycles_until(loop, rig, deadline, 1, not_running), 1);
  EXPECT_EQ(loop.snapshot().first_cause, rd::kFaultSensorRange)
      << rd::fault_names(loop.snapshot().first_cause);
  EXPECT_EQ(rig.last_target_nm(), 0.0);
}

TEST(RtLoop, AFrozenSensorFaultsAfterExactlyTheConfiguredSamples) {
  // Each sensor in turn keeps repeating its last reading while the rig turns (0.5 rad/s): FAULT
  // sensor_stuck in the cycle of the K-th repeated sample, torque 0 in that cycle's RPDO.
  constexpr int kStuck = 40;
  const char* const names[] = {"drive", "encoder", "displacement"};
  for (int node = 0; node < 3; ++node) {
    ScriptedRig rig;
    auto ctl = make_afhinf();
    auto cfg = test_config();
    cfg.faults.stuck_sensor_cycles = kStuck;
    rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, &rig_sleep});
    int64_t deadline = rig.now_ns();
    ASSERT_GT(cycles_until(loop, rig, deadline, 3000,
                           [&] { return loop.snapshot().state == rd::State::running; }),
              0);
    // A live rig runs on without the fault.
    ASSERT_EQ(cycles_until(loop, rig, deadline, 3 * kStuck,
                           [&] { return loop.snapshot().state != rd::State::running; }),
              -1)
        << names[node];
    rig.set_frozen(node, true);
    const int n = cycles_until(loop, rig, deadline, 10 * kStuck,
                               [&] { return loop.snapshot().state == rd::State::fault; });
    EXPECT_EQ(n, kStuck) << names[node];
    const rd::Snapshot s = loop.snapshot();
    EXPECT_EQ(s.first_cause, rd::kFaultSensorStuck)
        << names[node] << ": " << rd::fault_names(s.first_cause);
    EXPECT_EQ(rig.last_target_nm(), 0.0) << names[node];
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(s.fault_nodes[static_cast<std::size_t>(i)].stuck, i == node) << names[node];
      if (i == node) {
        EXPECT_EQ(s.fault_nodes[static_cast<std::size_t>(i)].unchanged_run,
                  static_cast<uint32_t>(kStuck));
      }
    }
  }
}

TEST(RtLoop, OverrunsBeyondTheLimitFault) {
  ScriptedRig rig;
  auto ctl = make_afhinf();
  auto cfg = test_config();
  cfg.faults.overrun_limit = 10;
  cfg.faults.overrun_window_cycles = 100;
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, &rig_sleep});
  int64_t deadline = rig.now_ns();
  ASSERT_GT(cycles_until(loop, rig, deadline, 3000,
                         [&] { return loop.snapshot().state == rd::State::running; }),
            0);
  for (int i = 0; i < 10; ++i) loop.account_missed(1);  // exactly the limit: still fine
  cycles_until(loop, rig, deadline, 1, [] { return false; });
  EXPECT_EQ(loop.snapshot().state, rd::State::running);
  loop.account_missed(1);
  cycles_until(loop, rig, deadline, 1, [] { return false; });
  EXPECT_EQ(loop.snapshot().state, rd::State::fault);
  EXPECT_EQ(loop.timing().overruns.load(), 11u);
}

TEST(RtLoop, ThreadedRunServesCommandsAndTheta) {
  ScriptedRig rig(/*real_clock=*/true);
  auto ctl = make_afhinf();
  auto cfg = test_config();
  cfg.loop.start_armed = false;
  cfg.rt.fifo_priority = 0;
  cfg.rt.lock_memory = false;
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl);
  std::thread t([&] { loop.run(); });
  auto wait_for = [&](rd::State s) {
    for (int i = 0; i < 5000 && loop.snapshot().state != s; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return loop.snapshot().state == s;
  };
  EXPECT_TRUE(wait_for(rd::State::disarmed));
  loop.post(rd::CommandKind::arm, 7);
  EXPECT_TRUE(wait_for(rd::State::running));
  EXPECT_EQ(loop.acked_seq(), 7u);
  // Let it run 150 cycles (not a fixed 100 ms: on a loaded machine the loop skips periods, and
  // a fixed sleep saw only 50 cycles once).
  for (int i = 0; i < 5000 && loop.timing().cycles.load() < 150; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  std::vector<double> f, g;
  EXPECT_TRUE(loop.copy_theta(f, g, 2'000'000'000));
  EXPECT_EQ(f.size(), static_cast<std::size_t>(ctl->theta_shape().size()));
  EXPECT_EQ(g.size(), f.size());
  EXPECT_EQ(rig.pre_operational_commands(), 0);
  EXPECT_TRUE(rig.operational());
  loop.post(rd::CommandKind::stop, 8);
  t.join();
  EXPECT_TRUE(loop.finished());
  EXPECT_EQ(loop.snapshot().state, rd::State::stopped);
  // After the stop ramp the nodes are put back to pre-operational (NMT 0x80 to all): a drive with
  // a heartbeat consumer then does not raise an EMCY when the master's heartbeat stops.
  EXPECT_EQ(rig.pre_operational_commands(), 1);
  EXPECT_FALSE(rig.operational());
  EXPECT_GT(loop.timing().wakeup_latency.count(), 100u);
}

TEST(AllocCounter, SeesAllocations) {
  // The proof above is only worth something if the counter does count.
  long n = 0;
  {
    rigdrive::test::CountAllocations count;
    std::vector<int> v(1000, 1);
    void* p = std::malloc(16);
    std::free(p);
    n = count.stop();
    EXPECT_EQ(v.size(), 1000u);
  }
  EXPECT_GE(n, 1);
}

// The stack the RT thread really uses, by painting: cycles to RUNNING, a node loss to FAULT, a
// reset back, on a thread whose stack (kThreadStackBytes, what rigdrived gives every thread) is
// filled with a pattern first; the deepest byte overwritten is the high-water mark. It must
// leave the thread's stack at least 4x the room it needs, the pre-fault of RtLoop::run()
// included.
TEST(RtLoop, StackHighWaterLeavesFourTimesTheRoomInTheThreadStack) {
  constexpr std::size_t kSize = rd::kThreadStackBytes;
  constexpr unsigned char kPaint = 0xA5;
  std::vector<unsigned char> stack(kSize, kPaint);
  struct Run {
    ScriptedRig rig;
    std::unique_ptr<rc::Controller> ctl = make_afhinf();
    rd::RtLoop loop{rd::rt_loop_params(test_config()), rig, *ctl,
                    rd::LoopClock{&rig_now, &rig, &rig_sleep}};
    int to_running = -1, to_fault = -1, back = -1;
  } run;
  auto body = [](void* p) -> void* {
    auto& r = *static_cast<Run*>(p);
    int64_t deadline = r.rig.now_ns();
    const auto state = [&] { return r.loop.snapshot().state; };
    r.to_running =
        cycles_until(r.loop, r.rig, deadline, 3000, [&] { return state() == rd::State::running; });
    r.rig.kill();
    r.to_fault =
        cycles_until(r.loop, r.rig, deadline, 100, [&] { return state() == rd::State::fault; });
    r.rig.boot();
    cycles_until(r.loop, r.rig, deadline, 60, [] { return false; });  // heartbeats again
    r.loop.post(rd::CommandKind::reset, 1);
    r.back =
        cycles_until(r.loop, r.rig, deadline, 3000, [&] { return state() == rd::State::running; });
    return nullptr;
  };
  pthread_attr_t attr;
  ASSERT_EQ(pthread_attr_init(&attr), 0);
  ASSERT_EQ(pthread_attr_setstack(&attr, stack.data(), kSize), 0);
  pthread_t th{};
  ASSERT_EQ(pthread_create(&th, &attr, body, &run), 0);
  ASSERT_EQ(pthread_join(th, nullptr), 0);
  pthread_attr_destroy(&attr);
  ASSERT_GT(run.to_running, 0);
  ASSERT_GT(run.to_fault, 0);
  ASSERT_GT(run.back, 0);
  std::size_t untouched = 0;  // the stack grows down from the top of the buffer
  while (untouched < kSize && stack[untouched] == kPaint) ++untouched;
  const std::size_t used = kSize - untouched;  // glibc's thread descriptor and TLS included
  EXPECT_GT(used, 1024u) << "the painting must see the thread's frames";
  std::cout << "[ figures  ] RT cycles' stack high-water " << used << " B of " << kSize
            << " B, pre-fault " << rd::kPrefaultStackBytes << " B\n";
  EXPECT_LE(4 * (used + rd::kPrefaultStackBytes), kSize);
}

// The bus's traffic in status: frames per second and the load they took at worst, over the
// snapshot's window (here 100 cycles of 1 ms at 1 Mbit/s). RUNNING, a cycle is the SYNC and the
// RPDO out, the four sensor TPDOs in: 660 bits, 0.66 of the period; the scripted nodes'
// heartbeats (every 50 SYNCs, three nodes) and the master's (100 ms) add 7 frames of 65 bits.
TEST(RtLoop, StatusShowsTheBusTrafficAndTheLoadItTakes) {
  ScriptedRig rig;
  auto ctl = make_afhinf();
  auto cfg = test_config();
  cfg.status.publish_hz = 10;
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, &rig_sleep});
  int64_t deadline = rig.now_ns();
  ASSERT_GT(cycles_until(loop, rig, deadline, 3000,
                         [&] { return loop.snapshot().state == rd::State::running; }),
            0);
  cycles_until(loop, rig, deadline, 300, [] { return false; });
  const rd::Snapshot s = loop.snapshot();
  ASSERT_EQ(s.state, rd::State::running);
  EXPECT_NEAR(s.bus_frames_per_s, 6070.0, 40.0);
  EXPECT_NEAR(s.bus_load, 0.66 + 7 * 65 / 100e3, 0.003);
}
