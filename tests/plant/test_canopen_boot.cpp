// The master's boot of a node (hal/master/node_boot.hpp, CiA 302 order) against the simulator's
// nodes as CANopen slaves on the fake bus: the whole sequence on the wire, the loop's frames
// afterwards, and every failure (identity, device type, missing object, abort while remapping, no
// boot-up, no CST) named by node, object and abort code.
#include <gtest/gtest.h>

#include <optional>
#include <string>
#include <vector>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/master/node_boot.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"

namespace rigdrive::plant::nodes {
namespace {

namespace hal = rigdrive::hal;
namespace obj = rigdrive::hal::obj;
constexpr int64_t kMs = 1'000'000;

std::array<hal::Eds, hal::kNodeRoleCount> shipped_eds(const hal::NodeIds& ids) {
  std::array<hal::Eds, hal::kNodeRoleCount> out;
  for (const NodeKind k : kNodeKinds) {
    if (!hal::NodeSet{}.has(k)) continue;  // the shipped three (no displacement_y)
    const std::string path =
        std::string(RIGDRIVE_EDS_DIR) + "/rig_" + std::string(to_string(k)) + ".eds";
    hal::EdsResult r = hal::load_eds(path, hal::node_id(ids, k));
    EXPECT_TRUE(std::holds_alternative<hal::Eds>(r)) << std::get<hal::EdsError>(r).describe();
    if (auto* e = std::get_if<hal::Eds>(&r)) out[index(k)] = *e;
  }
  return out;
}

struct Bench {
  explicit Bench(std::array<hal::Eds, hal::kNodeRoleCount> eds = shipped_eds({}))
      : sim(bus.add_endpoint()),
        master(bus.add_endpoint()),
        sniffer(bus.add_endpoint()),
        nodes(config(std::move(eds)), sim) {
    nodes.power_on(bus.now_ns());
    sniffer.set_queue_capacity(100000);
    drain(master);
    drain(sniffer);
  }
  static RigNodesConfig config(std::array<hal::Eds, hal::kNodeRoleCount> eds) {
    RigNodesConfig c;
    c.eds = std::move(eds);
    return c;
  }
  static std::vector<hal::CanFrame> drain(hal::FakeEndpoint& ep) {
    std::vector<hal::CanFrame> out;
    hal::CanFrame f;
    while (ep.receive(f, INT64_MIN) == hal::ReceiveResult::frame) out.push_back(f);
    return out;
  }
  void serve(int64_t now) {
    if (silent) return;
    hal::CanFrame f;
    while (sim.receive(f, now) == hal::ReceiveResult::frame) {
      if (nodes.on_frame(f, now) == RigNodes::Event::sync) nodes.answer_sync({}, now);
    }
    nodes.poll(now);
  }
  hal::NodeBootConfig boot_config(NodeKind k) {
    hal::NodeBootConfig c;
    c.role = k;
    c.node_id = hal::node_id(nodes.config().ids, k);
    c.device_type = k == NodeKind::drive ? 0x00020192u : 0u;
    c.vendor_id = 0x0E5D;
    c.product_code = k == NodeKind::drive ? 0x402u : k == NodeKind::encoder ? 0x406u : 0x404u;
    c.revision = 0x00010000;
    c.heartbeat_producer_ms = 100;
    c.heartbeat_consumer_ms = 500;
    c.loop_period_ns = 2'500'000;
    c.boot_up_timeout_ns = 100 * kMs;
    c.sdo = {10 * kMs, 1, 4096};
    return c;
  }
  hal::BootResult boot(const hal::NodeBootConfig& c) {
    hal::BootHooks h;
    h.now = [this] { return bus.now_ns(); };
    h.pump = [this](int64_t now) { serve(now); };
    return hal::boot_node(master, c, h);
  }
  std::vector<hal::CanFrame> sync() {
    master.send(hal::encode(hal::SyncMessage{0}));
    serve(bus.now_ns());
    return drain(master);
  }

  hal::FakeBus bus;
  hal::FakeEndpoint& sim;
  hal::FakeEndpoint& master;
  hal::FakeEndpoint& sniffer;
  RigNodes nodes;
  bool silent = false;
};

TEST(CanopenBoot, InterpolationPeriodEncoding) {
  const auto a = hal::interpolation_period(1'000'000);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->value, 1);
  EXPECT_EQ(a->index, -3);
  const auto b = hal::interpolation_period(2'500'000);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->value, 25);
  EXPECT_EQ(b->index, -4);
  const auto c = hal::interpolation_period(300'000'000);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->value, 3);
  EXPECT_EQ(c->index, -1);
  EXPECT_FALSE(hal::interpolation_period(0));
  EXPECT_FALSE(hal::interpolation_period(1'000'000'001));  // 1000000001 ns: no exact form
}

TEST(CanopenBoot, AllThreeNodesBootAndSendTheLoopsLayout) {
  Bench b;
  for (const NodeKind k : rigdrive::hal::kFixedLayoutRoles) {
    const hal::BootResult r = b.boot(b.boot_config(k));
    ASSERT_TRUE(r.ok) << r.message;
    EXPECT_EQ(r.sdo_retries, 0);
    b.serve(b.bus.now_ns());  // deliver the NMT start
    EXPECT_EQ(b.nodes.nmt(k).state(), hal::NmtState::operational);
  }
  const hal::BootResult again = b.boot(b.boot_config(NodeKind::drive));
  ASSERT_TRUE(again.ok) << again.message;
  b.serve(b.bus.now_ns());
  EXPECT_EQ(again.rated_torque_mnm, 10u);
  EXPECT_EQ(again.max_torque_permille, 10000u);
  const auto* od = b.nodes.dictionary(NodeKind::drive);
  EXPECT_EQ(od->get_signed(obj::kModesOfOperation, 0), 10);
  EXPECT_EQ(od->get_unsigned(obj::kInterpolationPeriod, 1), 25u);
  EXPECT_EQ(od->get_signed(obj::kInterpolationPeriod, 2), -4);
  EXPECT_EQ(od->get_unsigned(0x1017, 0), 100u);
  EXPECT_EQ(od->get_unsigned(0x1016, 1), (0x01u << 16) | 500u);
  int tpdos = 0;
  for (const auto& f : b.sync()) {
    hal::Message m;
    if (hal::decode(f, b.nodes.config().ids, m) == hal::DecodeError::ok &&
        (std::holds_alternative<hal::DriveTpdo1>(m) || std::holds_alternative<hal::DriveTpdo2>(m) ||
         std::holds_alternative<hal::EncoderTpdo>(m) ||
         std::holds_alternative<hal::DisplacementTpdo>(m))) {
      ++tpdos;
    }
  }
  EXPECT_EQ(tpdos, 4);
}

// A drive whose EDS has a third TPDO on by default (a vendor's torque-actual TPDO, every SYNC):
// the map does not use it, so the boot switches it off (COB-ID bit 31) and the bus carries only
// the loop's PDOs. Told nothing of the node's PDOs (tpdos 0), the boot leaves it on: the frame
// keeps coming, which is what the test must see first.
TEST(CanopenBoot, APdoTheMapDoesNotUseIsSwitchedOff) {
  auto eds = shipped_eds({});
  hal::Eds& drive = eds[index(NodeKind::drive)];
  const auto add = [&](uint16_t index, uint8_t sub, hal::DataType t, std::vector<uint8_t> v) {
    hal::EdsEntry e;
    e.index = index;
    e.sub = sub;
    e.name = "TPDO3";
    e.data_type = t;
    e.access = hal::Access::rw;
    e.value = std::move(v);
    drive.entries[{index, sub}] = e;
  };
  for (const uint16_t index : {uint16_t{0x1802}, uint16_t{0x1A02}}) {
    hal::EdsObject o;
    o.index = index;
    o.type = hal::ObjectType::record;
    o.sub_number = 3;
    drive.objects[index] = o;
  }
  add(0x1802, 0, hal::DataType::unsigned8, {2});
  add(0x1802, 1, hal::DataType::unsigned32, {0x90, 0x03, 0x00, 0x00});  // 0x390, on
  add(0x1802, 2, hal::DataType::unsigned8, {1});                        // every SYNC
  add(0x1A02, 0, hal::DataType::unsigned8, {1});
  add(0x1A02, 1, hal::DataType::unsigned32, {0x10, 0x00, 0x77, 0x60});  // 0x6077, 16 bits
  ASSERT_EQ(hal::eds_tpdo_count(drive), 3);
  const auto tpdo3_frames = [](Bench& b) {
    int n = 0;
    for (int i = 0; i < 3; ++i) {
      for (const auto& f : b.sync()) n += f.id == 0x390 ? 1 : 0;
    }
    return n;
  };
  {
    Bench b(eds);
    const hal::BootResult r = b.boot(b.boot_config(NodeKind::drive));
    ASSERT_TRUE(r.ok) << r.message;
    b.serve(b.bus.now_ns());
    EXPECT_EQ(tpdo3_frames(b), 3) << "the vendor's TPDO3 is not on: the test shows nothing";
  }
  Bench b(eds);
  hal::NodeBootConfig c = b.boot_config(NodeKind::drive);
  c.tpdos = 3;
  c.rpdos = 1;
  const hal::BootResult r = b.boot(c);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_EQ(r.pdos_disabled, 1);
  EXPECT_NE(r.message.find("1 PDO the map does not use switched off"), std::string::npos)
      << r.message;
  b.serve(b.bus.now_ns());
  EXPECT_EQ(b.nodes.dictionary(NodeKind::drive)->get_unsigned(0x1802, 1), 0x80000390u);
  EXPECT_EQ(tpdo3_frames(b), 0);
  // A second boot finds it off and leaves it so.
  const hal::BootResult again = b.boot(c);
  ASSERT_TRUE(again.ok) << again.message;
}

// The config's objects of a node are written in its boot after the remap and before the checks
// that read them: a drive's 0x6072 max torque set to 3000 per mille is what the boot then reads.
TEST(CanopenBoot, ConfiguredWritesComeBeforeTheChecksThatReadThem) {
  Bench b;
  hal::NodeBootConfig c = b.boot_config(NodeKind::drive);
  c.writes.push_back({obj::kMaxTorque, 0, 3000, 2});
  const hal::BootResult r = b.boot(c);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_EQ(r.max_torque_permille, 3000u);
  EXPECT_EQ(b.nodes.dictionary(NodeKind::drive)->get_unsigned(obj::kMaxTorque, 0), 3000u);
  // A write the device refuses fails the boot by name.
  hal::NodeBootConfig bad = b.boot_config(NodeKind::drive);
  bad.writes.push_back({0x6041, 0, 1, 2});  // the statusword is read-only
  const hal::BootResult refused = b.boot(bad);
  EXPECT_FALSE(refused.ok);
  EXPECT_EQ(refused.index, 0x6041);
  EXPECT_NE(refused.message.find("write 0x6041sub0 (configured value)"), std::string::npos)
      << refused.message;
}

// The drive in its own increments (signal map preset "cia402"): the boot reads 0x608F after the
// config's writes, so a drive set to 4096 increments per revolution is read as 2 pi / 4096 rad
// per count, and the simulated drive then reports its position in that unit.
TEST(CanopenBoot, TheDrivesOwnPositionUnitIsReadFrom0x608F) {
  Bench b;
  hal::SignalMap map = hal::rigdrive_signal_map();
  ASSERT_FALSE(hal::apply_preset(map, NodeKind::drive, "cia402"));
  hal::NodeBootConfig c = b.boot_config(NodeKind::drive);
  c.device_units = hal::device_units_of(map, NodeKind::drive);
  ASSERT_EQ(c.device_units.size(), 2u);  // position and velocity (the torque: 0x6076, step 5)
  hal::BootResult r = b.boot(c);
  ASSERT_TRUE(r.ok) << r.message;
  const double two_pi = 2.0 * 3.14159265358979323846;
  EXPECT_DOUBLE_EQ(r.device_scale[hal::index(hal::Signal::drive_position)], two_pi / 1048576);
  c.writes.push_back({obj::kPositionEncoderResolution, 1, 4096, 4});
  r = b.boot(c);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_DOUBLE_EQ(r.device_scale[hal::index(hal::Signal::drive_position)], two_pi / 4096);
  EXPECT_DOUBLE_EQ(r.device_scale[hal::index(hal::Signal::drive_velocity)], two_pi / 4096);
  // A resolution of 0 fails the boot, naming the signal and the object.
  hal::NodeBootConfig zero = b.boot_config(NodeKind::drive);
  zero.device_units = c.device_units;
  zero.writes.push_back({obj::kPositionEncoderResolution, 2, 0, 4});
  const hal::BootResult bad = b.boot(zero);
  EXPECT_FALSE(bad.ok);
  EXPECT_NE(bad.message.find("drive_position: 0x608Fsub2 (motor revolutions) is 0"),
            std::string::npos)
      << bad.message;
}

TEST(CanopenBoot, TheWireFollowsTheStandardOrder) {
  Bench b;
  ASSERT_TRUE(b.boot(b.boot_config(NodeKind::encoder)).ok);
  std::vector<hal::CanFrame> w = Bench::drain(b.sniffer);
  ASSERT_FALSE(w.empty());
  // First the NMT reset communication of node 0x20, then its boot-up.
  EXPECT_EQ(w[0].id, 0u);
  EXPECT_EQ(w[0].data[0], 0x82);
  EXPECT_EQ(w[0].data[1], 0x20);
  EXPECT_EQ(w[1].id, 0x720u);
  EXPECT_EQ(w[1].data[0], 0x00);
  // The SDO requests (0x620), as (command, index, sub).
  std::vector<std::array<uint32_t, 3>> req;
  for (const auto& f : w) {
    if (f.id == 0x620) {
      req.push_back({f.data[0], static_cast<uint32_t>(f.data[1] | f.data[2] << 8), f.data[3]});
    }
  }
  const std::vector<std::array<uint32_t, 3>> want = {
      {0x40, 0x1000, 0}, {0x40, 0x1018, 1}, {0x40, 0x1018, 2}, {0x40, 0x1018, 3}, {0x2B, 0x1017, 0},
      {0x23, 0x1016, 1}, {0x23, 0x1800, 1}, {0x2F, 0x1A00, 0}, {0x23, 0x1A00, 1}, {0x23, 0x1A00, 2},
      {0x2F, 0x1A00, 0}, {0x2F, 0x1800, 2}, {0x23, 0x1800, 1}};
  EXPECT_EQ(req, want);
  // Last: NMT start of 0x20.
  EXPECT_EQ(w.back().id, 0u);
  EXPECT_EQ(w.back().data[0], 0x01);
  EXPECT_EQ(w.back().data[1], 0x20);
}

TEST(CanopenBoot, WrongIdentityNamesNodeObjectAndValues) {
  Bench b;
  hal::NodeBootConfig c = b.boot_config(NodeKind::drive);
  c.product_code = 0x403;
  const hal::BootResult r = b.boot(c);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.index, 0x1018);
  EXPECT_EQ(r.sub, 2);
  EXPECT_EQ(r.message,
            "drive (node 0x10): 0x1018sub2 (product code): expected 0x00000403, device has "
            "0x00000402");
  EXPECT_NE(b.nodes.nmt(NodeKind::drive).state(), hal::NmtState::operational);
  c = b.boot_config(NodeKind::drive);
  c.device_type = 0x00020191;
  const hal::BootResult d = b.boot(c);
  EXPECT_FALSE(d.ok);
  EXPECT_EQ(d.index, 0x1000);
}

TEST(CanopenBoot, MissingObjectIsAnAbortNamedInTheMessage) {
  auto eds = shipped_eds({});
  eds[0].entries.erase({obj::kSupportedDriveModes, 0});
  eds[0].objects.erase(obj::kSupportedDriveModes);
  Bench b(eds);
  const hal::BootResult r = b.boot(b.boot_config(NodeKind::drive));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.index, obj::kSupportedDriveModes);
  EXPECT_EQ(r.abort_code, hal::sdo_abort::kNoObject);
  EXPECT_EQ(r.message,
            "drive (node 0x10): read 0x6502sub0 (supported drive modes): aborted by server: "
            "0x06020000 (object does not exist in the object dictionary)");
}

TEST(CanopenBoot, AbortWhileRemappingStopsTheBoot) {
  auto eds = shipped_eds({});
  eds[0].entries.at({obj::kPositionActual, 0}).pdo_mapping = false;
  Bench b(eds);
  const hal::BootResult r = b.boot(b.boot_config(NodeKind::drive));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.index, 0x1A00);
  EXPECT_EQ(r.sub, 2);
  EXPECT_EQ(r.abort_code, hal::sdo_abort::kNotMappable);
  EXPECT_NE(r.message.find("write 0x1A00sub2 (TPDO1 mapping entry)"), std::string::npos)
      << r.message;
  EXPECT_NE(b.nodes.nmt(NodeKind::drive).state(), hal::NmtState::operational);
}

TEST(CanopenBoot, DriveWithoutCstIsRefused) {
  auto eds = shipped_eds({});
  eds[0].entries.at({obj::kSupportedDriveModes, 0}).value = {0xA5, 0x01, 0, 0};  // no bit 9
  Bench b(eds);
  const hal::BootResult r = b.boot(b.boot_config(NodeKind::drive));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.index, obj::kSupportedDriveModes);
  EXPECT_NE(r.message.find("not supported"), std::string::npos) << r.message;
}

// The caller's acceptance (the daemon's check of the drive's torque unit) is the boot's last
// check: refused, the boot fails with its message, the torque unit read is still reported, and
// the drive gets no NMT start (a drive started with its PDOs running while status says "not
// booted" was what a node-canopen drive showed before).
TEST(CanopenBoot, ARefusedDriveUnitFailsTheBootBeforeTheNmtStart) {
  Bench b;
  hal::BootHooks h;
  h.now = [&b] { return b.bus.now_ns(); };
  h.pump = [&b](int64_t now) { b.serve(now); };
  hal::BootResult seen;
  h.accept = [&seen](const hal::BootResult& r) -> std::optional<std::string> {
    seen = r;
    return std::string("the rig's limit is more than the drive takes");
  };
  const hal::BootResult r = hal::boot_node(b.master, b.boot_config(NodeKind::drive), h);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.message, "drive (node 0x10): the rig's limit is more than the drive takes");
  EXPECT_GT(seen.rated_torque_mnm, 0u);
  EXPECT_EQ(r.rated_torque_mnm, seen.rated_torque_mnm);
  for (const hal::CanFrame& f : Bench::drain(b.sniffer)) {
    EXPECT_FALSE(f.id == 0 && f.data[0] == 0x01) << "an NMT start was sent";
  }
  b.serve(b.bus.now_ns());  // the node handles whatever the boot left queued
  EXPECT_NE(b.nodes.nmt(NodeKind::drive).state(), hal::NmtState::operational);
  // Accepted, the same boot ends with the start.
  h.accept = [](const hal::BootResult&) -> std::optional<std::string> { return std::nullopt; };
  const hal::BootResult ok = hal::boot_node(b.master, b.boot_config(NodeKind::drive), h);
  ASSERT_TRUE(ok.ok) << ok.message;
  b.serve(b.bus.now_ns());
  EXPECT_EQ(b.nodes.nmt(NodeKind::drive).state(), hal::NmtState::operational);
}

TEST(CanopenBoot, SilentNodeTimesOutWithoutBootUp) {
  Bench b;
  b.silent = true;
  const int64_t t0 = b.bus.now_ns();
  const hal::BootResult r = b.boot(b.boot_config(NodeKind::displacement));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.message,
            "displacement (node 0x30): no boot-up after NMT reset communication within 100 ms");
  EXPECT_EQ(b.bus.now_ns() - t0, 100 * kMs);
}

TEST(CanopenBoot, NodeThatStopsAnsweringSdoTimesOutAfterOneRetry) {
  Bench b;
  hal::NodeBootConfig c = b.boot_config(NodeKind::encoder);
  c.reset_communication = false;  // a heartbeat is enough to start; then silence
  ASSERT_TRUE(b.boot(b.boot_config(NodeKind::encoder)).ok);
  b.silent = true;
  hal::CanFrame hb = hal::encode(hal::HeartbeatMessage{0x20, hal::NmtState::operational});
  b.sim.send(hb);
  const hal::BootResult r = b.boot(c);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.index, 0x1000);
  EXPECT_EQ(r.abort_code, hal::sdo_abort::kTimeout);
  EXPECT_EQ(r.sdo_retries, 1);
  EXPECT_NE(r.message.find("SDO protocol timed out"), std::string::npos) << r.message;
}

}  // namespace
}  // namespace rigdrive::plant::nodes
