// Commissioning by SDO through the running loop (daemon/core/src/sdo_service.cpp, the loop's SDO
// relay): the RT loop runs on its thread over the embedded simulator bus whose nodes are the
// simulator's CANopen slaves (dictionary from config/eds, SDO server with the standard aborts),
// booted by SDO as rigdrived boots them; the test thread is the daemon's main thread. Read,
// write, aborts decoded to text, refused while RUNNING (by the service and by the RT thread's
// gate), bad arguments; the timeout against a rig whose nodes have no SDO server.
#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "embedded_bus.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/canopen_nodes.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/daemon/sdo_service.hpp"
#include "rigdrive/hal/master/node_boot.hpp"
#include "rigdrive/plant/bus_sim.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "scripted_rig.hpp"

namespace rd = rigdrive::daemon;
namespace rc = rigdrive::control;
namespace rh = rigdrive::hal;
namespace rp = rigdrive::plant;
using nlohmann::json;

namespace {

constexpr int64_t kPeriodNs = 2'000'000;
constexpr int64_t kSdoTimeoutNs = 100'000'000;

std::unique_ptr<rc::Controller> make_pid(int64_t period_ns) {
  rc::ControllerSettings s;
  s.period_s = static_cast<double>(period_ns) * 1e-9;
  std::string err;
  auto c = rc::make_controller("pid", s, &err);
  EXPECT_NE(c, nullptr) << err;
  return c;
}

rd::Config base_config(bool start_armed) {
  rd::Config cfg;
  cfg.bus.interface = "sim";
  cfg.loop.period_ns = kPeriodNs;
  cfg.loop.start_armed = start_armed;
  cfg.rt.fifo_priority = 0;
  cfg.rt.lock_memory = false;
  cfg.faults.overrun_limit = 1'000'000;
  cfg.faults.heartbeat_timeout_ms = 2000;
  cfg.faults.enable_timeout_ms = 10000;
  cfg.status.publish_hz = 500;
  cfg.bus.canopen.boot = true;
  cfg.bus.canopen.base_dir = RIGDRIVE_EDS_DIR;
  for (const rh::NodeRole r : rh::kFixedLayoutRoles)
    cfg.bus.canopen.nodes[rh::index(r)].eds = "rig_" + std::string(rh::to_string(r)) + ".eds";
  return cfg;
}

rd::SdoServiceConfig service_config(const rd::Config& cfg) {
  rd::SdoServiceConfig c;
  c.ids = rd::rt_loop_params(cfg).ids;
  for (const rh::NodeRole r : rh::kFixedLayoutRoles) {
    auto res = rh::load_eds(rd::eds_path(cfg.bus.canopen, rh::index(r)), rh::node_id(c.ids, r));
    EXPECT_TRUE(std::holds_alternative<rh::Eds>(res));
    if (auto* e = std::get_if<rh::Eds>(&res)) c.eds[rh::index(r)] = std::move(*e);
  }
  c.request_timeout_ns = kSdoTimeoutNs + 2 * kPeriodNs;
  return c;
}

// The simulator's slaves on the embedded bus, booted by SDO, then the loop on its own thread.
class SdoCommissioning : public ::testing::Test {
 protected:
  void start(bool start_armed) {
    cfg_ = base_config(start_armed);
    ASSERT_FALSE(rd::sim_config_from(cfg_, sc_).has_value());
    rig_ = std::make_unique<rp::EmbeddedRig>(sc_);
    rig_->start();
    const auto params = rd::rt_loop_params(cfg_);
    for (const rh::NodeRole r : rh::kFixedLayoutRoles) {
      rh::NodeBootConfig b;
      b.role = r;
      b.node_id = rh::node_id(params.ids, r);
      b.loop_period_ns = kPeriodNs;
      const rh::BootResult res = rh::boot_node(rig_->master_bus(), b);
      ASSERT_TRUE(res.ok) << res.message;
    }
    ctl_ = make_pid(kPeriodNs);
    loop_ = std::make_unique<rd::RtLoop>(params, rig_->master_bus(), *ctl_);
    service_ = std::make_unique<rd::SdoService>(*loop_, service_config(cfg_));
    rt_ = std::thread([this] { loop_->run(); });
  }
  bool wait_state(rd::State s, int timeout_ms = 20000) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < until) {
      if (loop_->snapshot().state == s) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
  void TearDown() override {
    if (rt_.joinable()) {
      (void)loop_->post(rd::CommandKind::stop, 99);
      rt_.join();
    }
    if (rig_) rig_->stop();
  }
  static json req(json node, json index, json sub) {
    return {{"node", std::move(node)}, {"index", std::move(index)}, {"sub", std::move(sub)}};
  }

  rd::Config cfg_;
  int64_t retry_ns_ = 0;  // the daemon's bus.canopen.boot_retry_ms (0: only on boot-up)
  rp::BusSimConfig sc_;
  std::unique_ptr<rp::EmbeddedRig> rig_;
  std::unique_ptr<rc::Controller> ctl_;
  std::unique_ptr<rd::RtLoop> loop_;
  std::unique_ptr<rd::SdoService> service_;
  std::thread rt_;
};

}  // namespace

TEST_F(SdoCommissioning, ReadsAndWritesTypedFromTheEds) {
  start(false);
  ASSERT_TRUE(wait_state(rd::State::disarmed)) << rd::state_name(loop_->snapshot().state);

  // The boot set CST: 0x6060 reads 10, typed INTEGER8 from the drive's EDS.
  rd::SdoReply r = service_->read(req("drive", "0x6060", 0));
  ASSERT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
  EXPECT_EQ(r.result["value"], 10);
  EXPECT_EQ(r.result["type"], "INTEGER8");
  EXPECT_EQ(r.result["type_from"], "eds");
  EXPECT_EQ(r.result["hex"], "0A");
  EXPECT_EQ(r.result["node_id"], 0x10);
  EXPECT_EQ(r.result["object"], "0x6060sub0 (Modes of operation)");

  // By node id, in hex; the encoder's product code.
  r = service_->read(req("0x20", 0x1018, 2));
  ASSERT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
  EXPECT_EQ(r.result["node"], "encoder");
  EXPECT_EQ(r.result["value"], 0x406);

  // A visible string longer than 4 bytes: a segmented upload through the relay.
  r = service_->read(req("drive", "0x1008", 0));
  ASSERT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
  EXPECT_EQ(r.result["value"], "rigdrive sim drive");
  EXPECT_EQ(r.result["type"], "VISIBLE_STRING");

  // Write the heartbeat producer time, read it back.
  json w = req("displacement", "0x1017", "0");
  w["value"] = "250";
  r = service_->write(w);
  ASSERT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
  EXPECT_EQ(r.result["value"], 250);
  EXPECT_EQ(r.result["hex"], "FA 00");
  EXPECT_EQ(r.result["operation"], "write");
  r = service_->read(req(48, "0x1017", 0));
  ASSERT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
  EXPECT_EQ(r.result["value"], 250);
  EXPECT_EQ(r.result["type"], "UNSIGNED16");

  // The loop went on meanwhile: still DISARMED, the nodes healthy, the relay counted.
  EXPECT_EQ(loop_->snapshot().state, rd::State::disarmed);
  EXPECT_GE(loop_->sdo_sent(), 6u);
  EXPECT_EQ(loop_->sdo_refused(), 0u);
}

TEST_F(SdoCommissioning, AbortsAreDecodedToText) {
  start(false);
  ASSERT_TRUE(wait_state(rd::State::disarmed));
  rd::SdoReply r = service_->read(req("drive", "0x1234", 0));
  EXPECT_EQ(r.kind, rd::SdoReplyKind::failed);
  EXPECT_EQ(r.message,
            "drive (node 0x10): read 0x1234sub0: aborted by server: 0x06020000 (object does not "
            "exist in the object dictionary)");
  json w = req("drive", "0x1018", 1);
  w["value"] = 5;
  r = service_->write(w);
  EXPECT_EQ(r.kind, rd::SdoReplyKind::failed);
  EXPECT_EQ(r.message,
            "drive (node 0x10): write 0x1018sub1 (Vendor-ID): aborted by server: 0x06010002 "
            "(attempt to write a read only object)");
  // A type the EDS does not know lets a write through to the node, which judges it.
  w = req("encoder", "0x2345", 0);
  w["value"] = 1;
  w["type"] = "u8";
  r = service_->write(w);
  EXPECT_EQ(r.kind, rd::SdoReplyKind::failed);
  EXPECT_NE(r.message.find("0x06020000"), std::string::npos) << r.message;
}

TEST_F(SdoCommissioning, RefusedWhileRunningAndTheRtThreadNeverSendsOne) {
  start(true);
  ASSERT_TRUE(wait_state(rd::State::running)) << rd::state_name(loop_->snapshot().state);
  const uint64_t sent_before = loop_->sdo_sent();
  rd::SdoReply r = service_->read(req("drive", "0x6060", 0));
  EXPECT_EQ(r.kind, rd::SdoReplyKind::refused);
  EXPECT_EQ(r.message,
            "sdo_read refused while RUNNING: SDO access is for commissioning, never while the "
            "loop controls the drive (disarm first)");
  // A request that slips past the service's check (the loop entered RUNNING meanwhile) is
  // dropped by the RT thread and the transfer reports it.
  rh::SdoClientTransfer t(0x10);
  const rh::CanFrame first = t.start_upload(0x6060, 0, rh::monotonic_now_ns());
  const rd::RelayedTransfer rt = rd::run_relayed_transfer(*loop_, t, first);
  EXPECT_TRUE(rt.refused);
  EXPECT_EQ(loop_->sdo_refused(), 1u);
  EXPECT_EQ(loop_->sdo_sent(), sent_before) << "an SDO frame went out while RUNNING";
  EXPECT_EQ(loop_->snapshot().state, rd::State::running);
  // disarm: commissioning works again.
  (void)loop_->post(rd::CommandKind::disarm, 1);
  ASSERT_TRUE(wait_state(rd::State::disarmed));
  r = service_->read(req("drive", "0x6060", 0));
  EXPECT_EQ(r.kind, rd::SdoReplyKind::ok) << r.message;
}

TEST_F(SdoCommissioning, BadArgumentsNameWhatIsWrong) {
  start(false);
  ASSERT_TRUE(wait_state(rd::State::disarmed));
  const uint64_t sent_before = loop_->sdo_sent();
  auto bad = [&](const json& params, bool write) {
    const rd::SdoReply r = write ? service_->write(params) : service_->read(params);
    EXPECT_EQ(r.kind, rd::SdoReplyKind::bad_params) << params.dump() << ": " << r.message;
    return r.message;
  };
  EXPECT_EQ(bad(req(5, 0x1000, 0), false),
            "node: 0x05 is not one of this rig's nodes (drive 0x10, encoder 0x20, "
            "displacement 0x30, displacement_y 0x31)");
  EXPECT_EQ(bad({{"node", "drive"}, {"index", 0x1000}}, false), "sub: missing");
  json w = req("drive", "0x6060", 0);
  w["value"] = 200;
  EXPECT_EQ(bad(w, true), "value '200' does not fit INTEGER8 (-128..127, or 0x hex)");
  w["type"] = "u16";
  EXPECT_EQ(bad(w, true),
            "type: 0x6060sub0 (Modes of operation) is INTEGER8 in the drive's EDS; 'u16' does "
            "not match (leave type out, or hex)");
  w = req("drive", "0x2345", 0);
  w["value"] = 1;
  EXPECT_NE(bad(w, true).find("type: 0x2345sub0 is not in the drive's EDS: give its type (u8"),
            std::string::npos);
  EXPECT_EQ(loop_->sdo_sent(), sent_before) << "a bad request reached the bus";
}

namespace {
int64_t rig_now(void* ctx) {
  return static_cast<rigdrive::test::ScriptedRig*>(ctx)->now_ns();
}
}  // namespace

TEST(SdoServiceTimeout, ANodeThatNeverAnswersTimesOutAfterOneRetry) {
  // The scripted rig's nodes have no SDO server: silence after every request.
  rigdrive::test::ScriptedRig rig(true);
  rd::Config cfg = base_config(false);
  cfg.loop.period_ns = 1'000'000;
  auto ctl = make_pid(cfg.loop.period_ns);
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, nullptr});
  rd::SdoServiceConfig sc = service_config(cfg);
  sc.request_timeout_ns = 50'000'000;
  rd::SdoService service(loop, std::move(sc));
  std::thread rt([&] { loop.run(); });
  const auto t0 = std::chrono::steady_clock::now();
  const rd::SdoReply r = service.read({{"node", "drive"}, {"index", "0x6060"}, {"sub", 0}});
  const double elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  (void)loop.post(rd::CommandKind::stop, 1);
  rt.join();
  EXPECT_EQ(r.kind, rd::SdoReplyKind::failed);
  EXPECT_EQ(r.message,
            "drive (node 0x10): read 0x6060sub0 (Modes of operation): no answer: aborted by "
            "client: 0x05040000 (SDO protocol timed out) (after 1 retry on timeout)");
  // Two timeouts of 50 ms (the first request, its one retry), not more.
  EXPECT_GE(elapsed_ms, 100.0);
  EXPECT_LT(elapsed_ms, 1000.0);
  EXPECT_GE(loop.sdo_sent(), 2u) << "the request and its retry";
}

// ---- Boot failure and re-boot through the running loop (hal::BootService) ----------------------

namespace {

// rigdrived's own boot configs with the test's SDO and boot-up timeouts.
std::array<rh::NodeBootConfig, rd::kNodeCount> test_boot_configs(const rd::Config& cfg) {
  std::array<rh::NodeBootConfig, rd::kNodeCount> b = rd::boot_configs(cfg);
  for (auto& c : b) {
    c.sdo.timeout_ns = kSdoTimeoutNs;
    c.boot_up_timeout_ns = 1'000'000'000;
  }
  return b;
}

class CanopenReboot : public ::testing::Test {
 protected:
  void start(std::array<rh::NodeBootConfig, rd::kNodeCount> boots,
             const std::function<void(rp::BusSimConfig&)>& adjust = {}) {
    cfg_ = base_config(false);
    ASSERT_FALSE(rd::sim_config_from(cfg_, sc_).has_value());
    if (adjust) adjust(sc_);
    rig_ = std::make_unique<rp::EmbeddedRig>(sc_);
    rig_->start();
    nodes_ = std::make_unique<rh::BootService>(boots);
    for (const rh::NodeRole r : rh::kFixedLayoutRoles)
      (void)nodes_->boot_on_bus(rig_->master_bus(), r);
    ctl_ = make_pid(kPeriodNs);
    loop_ = std::make_unique<rd::RtLoop>(rd::rt_loop_params(cfg_), rig_->master_bus(), *ctl_);
    nodes_->start(rd::loop_side(*loop_, retry_ns_));
    rt_ = std::thread([this] { loop_->run(); });
  }
  // The daemon's supervision: boot-ups to the boot service (which boots and retries on its own
  // thread), until pred or timeout.
  template <typename Pred>
  bool supervise_until(Pred pred, int timeout_ms) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < until) {
      while (auto e = loop_->pop_event()) (void)rd::forward_boot_up(*nodes_, *e);
      if (pred()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return false;
  }
  rd::State state() const { return loop_->snapshot().state; }
  void nmt_reset_node(uint8_t id) {  // a node that reboots (power cycle): its EDS defaults
    rh::SdoRelayBus bus(loop_->sdo_relay(), id, rh::monotonic_now_ns() + 3'000'000'000);
    ASSERT_TRUE(bus.leased());
    ASSERT_EQ(bus.send(rh::encode(rh::NmtMessage{rh::NmtCommand::reset_node, id})),
              rh::SendResult::ok);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));  // sent by the next cycle
  }
  void TearDown() override {
    if (rt_.joinable()) {
      (void)loop_->post(rd::CommandKind::stop, 99);
      rt_.join();
    }
    if (nodes_) nodes_->stop();
    if (rig_) rig_->stop();
  }
  [[nodiscard]] json status() const { return rd::canopen_status_json(*nodes_); }
  [[nodiscard]] rd::NodeBootState node(rh::NodeRole r) const { return nodes_->state(r); }
  rd::Config cfg_;
  int64_t retry_ns_ = 0;  // the daemon's bus.canopen.boot_retry_ms (0: only on boot-up)
  rp::BusSimConfig sc_;
  std::unique_ptr<rp::EmbeddedRig> rig_;
  std::unique_ptr<rh::BootService> nodes_;
  std::unique_ptr<rc::Controller> ctl_;
  std::unique_ptr<rd::RtLoop> loop_;
  std::thread rt_;
};

}  // namespace

TEST_F(CanopenReboot, ANodeThatRebootsIsBootedAgainThroughTheLoop) {
  start(test_boot_configs(base_config(false)));
  ASSERT_TRUE(nodes_->all_booted()) << status().dump();
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::disarmed; }, 20000));
  // The encoder reboots: back to its vendor mapping (no loop PDO), boot-up frame.
  nmt_reset_node(0x20);
  ASSERT_TRUE(supervise_until([&] { return node(rh::NodeRole::encoder).boots == 2; }, 10000))
      << status().dump();
  EXPECT_EQ(state(), rd::State::fault) << "no torque while a node is not ours";
  EXPECT_TRUE(node(rh::NodeRole::encoder).booted) << node(rh::NodeRole::encoder).message;
  EXPECT_EQ(node(rh::NodeRole::drive).boots, 1u) << "only the node that rebooted";
  // The operator's reset: the remapped encoder's PDOs flow again.
  (void)loop_->post(rd::CommandKind::reset, 1);
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::disarmed; }, 20000))
      << rd::state_name(state()) << " " << status().dump();
  EXPECT_EQ(loop_->snapshot().nodes[1].missing_run, 0u);
}

TEST_F(CanopenReboot, TheSimulatorsRebootFaultWhileRunningFaultsThenTheNodeIsBootedAgain) {
  // rigdrive-sim's fault command `reboot encoder` (plant_sim/nodes/src/faults.cpp), 0.5 s of rig
  // time after the first SYNC, while the loop is RUNNING.
  start(test_boot_configs(base_config(false)), [](rp::BusSimConfig& sc) {
    sc.hold_until_enabled = false;
    rigdrive::plant::nodes::TimedFault f;
    ASSERT_FALSE(rigdrive::plant::nodes::parse_timed_fault("0.5:reboot encoder", f));
    sc.faults.push_back(f);
  });
  (void)loop_->post(rd::CommandKind::arm, 1);
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::running; }, 20000));
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::fault; }, 20000))
      << rd::state_name(state());
  EXPECT_EQ(loop_->snapshot().torque_nm, 0.0);
  EXPECT_TRUE(loop_->snapshot().first_cause & rd::kFaultNodeState)
      << rd::fault_names(loop_->snapshot().first_cause);
  ASSERT_TRUE(supervise_until([&] { return node(rh::NodeRole::encoder).boots == 2; }, 10000))
      << status().dump();
  (void)loop_->post(rd::CommandKind::reset, 2);
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::running; }, 20000))
      << rd::state_name(state()) << " " << status().dump();
  EXPECT_EQ(node(rh::NodeRole::drive).boots, 1u);
}

TEST_F(CanopenReboot, AFailedBootKeepsTheLoopOutOfEnablingAndNamesNodeObjectAndAbort) {
  auto boots = test_boot_configs(base_config(false));
  boots[rh::index(rh::NodeRole::displacement)].product_code = 0x999;  // the wrong device
  start(boots);
  const auto s = [&] { return node(rh::NodeRole::displacement); };
  EXPECT_FALSE(s().booted);
  EXPECT_EQ(s().message,
            "displacement (node 0x30): 0x1018sub2 (product code): expected 0x00000999, device "
            "has 0x00000404");
  EXPECT_EQ(status()["displacement"]["object"], "0x1018sub2");
  // The daemon runs on, out of ENABLING: no NMT start, no torque.
  EXPECT_FALSE(supervise_until(
      [&] { return state() != rd::State::wait_nodes && state() != rd::State::init; }, 1000))
      << rd::state_name(state());
  EXPECT_EQ(loop_->snapshot().torque_nm, 0.0);
  // It reboots: booted again, fails again the same way (still the wrong device).
  nmt_reset_node(0x30);
  ASSERT_TRUE(supervise_until([&] { return s().failures == 2; }, 10000)) << status().dump();
  EXPECT_EQ(state(), rd::State::wait_nodes);
}

TEST_F(CanopenReboot, AnAbortDuringTheBootIsNamedWithItsCode) {
  // The simulated drive lacks 0x6502 (supported drive modes): its SDO server aborts the read.
  start(test_boot_configs(base_config(false)), [](rp::BusSimConfig& sc) {
    auto& eds = (*sc.nodes.eds)[rh::index(rh::NodeRole::drive)];
    eds.entries.erase({0x6502, 0});
    eds.objects.erase(0x6502);
  });
  const rd::NodeBootState s = node(rh::NodeRole::drive);
  EXPECT_FALSE(s.booted);
  EXPECT_EQ(s.index, 0x6502);
  EXPECT_EQ(s.abort_code, rh::sdo_abort::kNoObject);
  const json j = status()["drive"];
  EXPECT_EQ(j["abort_code"], "0x06020000 (object does not exist in the object dictionary)");
  EXPECT_NE(j["message"].get<std::string>().find("drive (node 0x10): read 0x6502sub0"),
            std::string::npos)
      << j.dump();
  EXPECT_TRUE(node(rh::NodeRole::encoder).booted) << "the other nodes boot on";
  EXPECT_FALSE(supervise_until(
      [&] { return state() != rd::State::wait_nodes && state() != rd::State::init; }, 500));
}

// Run-time faults of the simulator's slaves (plant_sim/nodes/src/faults.cpp) against the boot
// through the running loop: a node that stops answering SDO, a node that comes back as another
// device, a node that aborts one object. Each re-boot fails with the node, object and cause in
// the status; the node stays not booted (no NMT start, no torque); once the fault is gone the
// periodic retry boots it again although it sends no further boot-up.
TEST_F(CanopenReboot, RunTimeSdoFaultsFailTheReBootAndThePeriodicRetryRecovers) {
  auto boots = test_boot_configs(base_config(false));
  boots[rh::index(rh::NodeRole::drive)].product_code = 0x402;  // the drive's EDS identity
  retry_ns_ = 300'000'000;
  start(boots, [](rp::BusSimConfig& sc) {
    sc.hold_until_enabled = false;
    for (const char* f : {"0.2:sdo encoder silent", "0.3:reboot encoder", "1.5:sdo encoder normal",
                          "2.5:identity drive 0x999", "2.6:reboot drive", "3.5:identity drive off",
                          "4.5:sdo-abort displacement 0x1A00", "4.6:reboot displacement",
                          "5.5:sdo-abort displacement off"}) {
      rigdrive::plant::nodes::TimedFault tf;
      ASSERT_FALSE(rigdrive::plant::nodes::parse_timed_fault(f, tf)) << f;
      sc.faults.push_back(tf);
    }
  });
  ASSERT_TRUE(nodes_->all_booted()) << status().dump();
  const auto enc = [&] { return node(rh::NodeRole::encoder); };
  const auto drv = [&] { return node(rh::NodeRole::drive); };
  const auto dsp = [&] { return node(rh::NodeRole::displacement); };

  // The encoder reboots and answers no SDO: its re-boot times out.
  ASSERT_TRUE(supervise_until([&] { return enc().failures >= 1; }, 20000)) << status();
  EXPECT_FALSE(enc().booted);
  EXPECT_NE(enc().message.find("encoder (node 0x20)"), std::string::npos) << enc().message;
  EXPECT_EQ(enc().abort_code, rh::sdo_abort::kTimeout) << enc().message;
  EXPECT_EQ(loop_->snapshot().torque_nm, 0.0);
  EXPECT_NE(state(), rd::State::running);
  // It answers again but sends no boot-up: only the periodic retry brings it back.
  ASSERT_TRUE(supervise_until([&] { return enc().booted; }, 20000)) << status().dump();
  EXPECT_GE(enc().retries, 1u);
  EXPECT_EQ(enc().boots, 2u);

  // The drive comes back as another device: named, not booted, until it is ours again.
  ASSERT_TRUE(supervise_until([&] { return drv().failures >= 1; }, 20000)) << status();
  EXPECT_FALSE(drv().booted);
  EXPECT_EQ(drv().message,
            "drive (node 0x10): 0x1018sub2 (product code): expected 0x00000402, device has "
            "0x00000999");
  EXPECT_EQ(status()["drive"]["object"], "0x1018sub2");
  EXPECT_EQ(loop_->snapshot().torque_nm, 0.0);
  ASSERT_TRUE(supervise_until([&] { return drv().booted; }, 20000)) << status().dump();
  EXPECT_GE(drv().retries, 1u);

  // The displacement sensor aborts its TPDO mapping object: the abort code and the object.
  ASSERT_TRUE(supervise_until([&] { return dsp().failures >= 1; }, 20000)) << status();
  EXPECT_FALSE(dsp().booted);
  EXPECT_EQ(dsp().index, 0x1A00) << dsp().message;
  EXPECT_EQ(dsp().abort_code, rh::sdo_abort::kGeneral) << dsp().message;
  EXPECT_EQ(status()["displacement"]["abort_code"], "0x08000000 (general error)");
  ASSERT_TRUE(supervise_until([&] { return dsp().booted; }, 20000)) << status().dump();
  EXPECT_GE(dsp().retries, 1u);
  EXPECT_TRUE(nodes_->all_booted());
  EXPECT_EQ(status()["encoder"]["retries"], enc().retries);
}

// The boot service runs a re-boot on its own thread: the supervising thread (the daemon's, which
// serves the status socket) is never held up by it, the status shows the node as booting while
// it runs, and a commissioning transfer asked for meanwhile is refused as busy instead of
// interleaving its frames with the boot's.
TEST_F(CanopenReboot, AReBootRunsBesideTheSupervisionAndHoldsTheSdoChannel) {
  auto boots = test_boot_configs(base_config(false));
  // A generous request timeout: a late answer must never race a retry on a loaded host.
  boots[rh::index(rh::NodeRole::encoder)].sdo.timeout_ns = 1'000'000'000;
  start(boots, [](rp::BusSimConfig& sc) {
    sc.hold_until_enabled = false;
    // Answers each SDO request 60 ms late (well within the request timeout): the re-boot
    // succeeds, slowly, as a real node on a busy bus might.
    for (const char* f : {"0.2:sdo encoder late 60", "0.3:reboot encoder"}) {
      rigdrive::plant::nodes::TimedFault tf;
      ASSERT_FALSE(rigdrive::plant::nodes::parse_timed_fault(f, tf)) << f;
      sc.faults.push_back(tf);
    }
  });
  ASSERT_TRUE(nodes_->all_booted()) << status().dump();
  rd::SdoServiceConfig sc;
  sc.ids = rd::rt_loop_params(cfg_).ids;
  sc.request_timeout_ns = kSdoTimeoutNs;
  rd::SdoService service(*loop_, sc);

  // Supervise as the daemon does; time every turn of it while the re-boot runs.
  bool seen_booting = false;
  int64_t longest_turn_ns = 0;
  rd::SdoReply during{};
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < until && node(rh::NodeRole::encoder).boots < 2 &&
         node(rh::NodeRole::encoder).failures == 0) {
    const int64_t t0 = rh::monotonic_now_ns();
    while (auto e = loop_->pop_event()) (void)rd::forward_boot_up(*nodes_, *e);
    const json st = status();
    if (st["encoder"]["booting"].get<bool>() && !seen_booting) {
      seen_booting = true;
      EXPECT_FALSE(st["encoder"]["booted"].get<bool>()) << st.dump();
      during = service.read(json{{"node", "drive"}, {"index", "0x1000"}, {"sub", 0}});
    }
    longest_turn_ns = std::max(longest_turn_ns, rh::monotonic_now_ns() - t0);
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const rd::NodeBootState enc = node(rh::NodeRole::encoder);
  ASSERT_TRUE(seen_booting) << status().dump();
  EXPECT_EQ(enc.boots, 2u) << enc.message;
  EXPECT_TRUE(enc.booted) << enc.message;
  EXPECT_GE(enc.busy_until_ns - enc.busy_from_ns, 500'000'000)
      << "a slow node's boot takes many SDO timeouts";
  // One turn takes microseconds; the bound leaves room for a loaded host, not for a boot.
  EXPECT_LT(longest_turn_ns, 200'000'000) << "the supervision waited for the boot";
  EXPECT_EQ(during.kind, rd::SdoReplyKind::refused) << during.message;
  EXPECT_NE(during.message.find("boot is using the SDO channel"), std::string::npos)
      << during.message;
  EXPECT_FALSE(status()["encoder"]["booting"].get<bool>());
}

// A node that reboots in the middle of its re-boot (CiA 302: a boot-up during the boot restarts
// it): the mapping written before the reboot is gone, so that boot must not count. It fails
// naming the reboot and the node is booted again; afterwards its PDOs flow.
TEST_F(CanopenReboot, ANodeThatRebootsDuringItsBootIsBootedAgain) {
  auto boots = test_boot_configs(base_config(false));
  // A generous request timeout: a late answer must never race a retry on a loaded host.
  boots[rh::index(rh::NodeRole::encoder)].sdo.timeout_ns = 1'000'000'000;
  start(boots, [](rp::BusSimConfig& sc) {
    sc.hold_until_enabled = false;
    // Every SDO answer 80 ms late: the re-boot from 0.3 s takes over a second, and the second
    // reboot at 0.8 s falls inside it (past its reset communication and first transfers).
    for (const char* f : {"0.2:sdo encoder late 80", "0.3:reboot encoder", "0.8:reboot encoder"}) {
      rigdrive::plant::nodes::TimedFault tf;
      ASSERT_FALSE(rigdrive::plant::nodes::parse_timed_fault(f, tf)) << f;
      sc.faults.push_back(tf);
    }
  });
  ASSERT_TRUE(nodes_->all_booted()) << status().dump();
  const auto enc = [&] { return node(rh::NodeRole::encoder); };
  ASSERT_TRUE(supervise_until([&] { return enc().failures >= 1; }, 20000)) << status().dump();
  EXPECT_EQ(enc().message,
            "encoder (node 0x20): rebooted during its boot (a second boot-up): "
            "booted again");
  ASSERT_TRUE(supervise_until([&] { return enc().booted; }, 20000)) << status().dump();
  EXPECT_EQ(enc().boots, 2u);
  (void)loop_->post(rd::CommandKind::reset, 1);
  ASSERT_TRUE(supervise_until([&] { return state() == rd::State::disarmed; }, 20000))
      << rd::state_name(state()) << " " << status().dump();
  EXPECT_EQ(loop_->snapshot().nodes[1].missing_run, 0u) << "the encoder's PDOs flow again";
}
