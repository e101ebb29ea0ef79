// The simulator's nodes as CANopen slaves (RigNodesConfig::eds): object dictionary from the
// shipped EDS files, SDO server with standard aborts, vendor defaults that are not the loop's
// layout, PDO mapping that follows what a master writes (CiA 301 §7.5.2.35/36 order), heartbeat
// from 0x1017, NMT reset communication restoring the defaults, torque only in CST.
#include <gtest/gtest.h>

#include <vector>

#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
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

struct Slaves {
  static RigNodesConfig config() {
    RigNodesConfig c;
    c.eds = shipped_eds(c.ids);
    return c;
  }
  Slaves() : sim(bus.add_endpoint()), master(bus.add_endpoint()), nodes(config(), sim) {
    nodes.power_on(bus.now_ns());
    drain();
  }
  void serve(int64_t now) {
    hal::CanFrame f;
    while (sim.receive(f, now) == hal::ReceiveResult::frame) {
      if (nodes.on_frame(f, now) == RigNodes::Event::sync) nodes.answer_sync({}, now);
    }
    nodes.poll(now);
  }
  hal::SdoChannel channel(NodeKind k) {
    hal::SdoChannel c(master, hal::node_id(nodes.config().ids, k), {5 * kMs, 1, 4096});
    c.now = [this] { return bus.now_ns(); };
    c.pump = [this](int64_t now) { serve(now); };
    return c;
  }
  hal::SdoResult write(NodeKind k, uint16_t index, uint8_t sub, uint64_t v, std::size_t size) {
    return channel(k).download(index, sub, hal::le_bytes(v, size));
  }
  std::vector<hal::CanFrame> drain() {
    std::vector<hal::CanFrame> out;
    hal::CanFrame f;
    while (master.receive(f, bus.now_ns()) == hal::ReceiveResult::frame) out.push_back(f);
    return out;
  }
  std::vector<hal::CanFrame> sync() {
    master.send(hal::encode(hal::SyncMessage{0}));
    serve(bus.now_ns());
    return drain();
  }
  void nmt(hal::NmtCommand c) {
    master.send(hal::encode(hal::NmtMessage{c, 0}));
    serve(bus.now_ns());
  }
  // Remaps one PDO to the loop's layout in the standard order.
  void remap(const hal::PdoLayout& p) {
    const uint32_t cob = p.cob_base + hal::node_id(nodes.config().ids, p.role);
    ASSERT_TRUE(write(p.role, p.comm_index(), 1, cob | hal::kCobIdInvalid, 4).ok());
    ASSERT_TRUE(write(p.role, p.mapping_index(), 0, 0, 1).ok());
    for (uint8_t i = 0; i < p.count; ++i) {
      const auto r = write(p.role, p.mapping_index(), static_cast<uint8_t>(i + 1),
                           p.entries[i].mapping_value(), 4);
      ASSERT_TRUE(r.ok()) << r.describe();
    }
    ASSERT_TRUE(write(p.role, p.mapping_index(), 0, p.count, 1).ok());
    ASSERT_TRUE(write(p.role, p.comm_index(), 2, p.transmission_type, 1).ok());
    ASSERT_TRUE(write(p.role, p.comm_index(), 1, cob, 4).ok());
  }

  hal::FakeBus bus;
  hal::FakeEndpoint& sim;
  hal::FakeEndpoint& master;
  RigNodes nodes;
};

TEST(SimSlaves, IdentityAndDeviceTypeOverSdo) {
  Slaves s;
  auto dt = s.channel(NodeKind::drive).upload(0x1000, 0);
  ASSERT_TRUE(dt.ok()) << dt.describe();
  EXPECT_EQ(hal::le_value(dt.data).value_or(0) & 0xFFFF, 0x0192u);
  auto name = s.channel(NodeKind::drive).upload(0x1008, 0);  // segmented: longer than 4 bytes
  ASSERT_TRUE(name.ok()) << name.describe();
  EXPECT_EQ(std::string(name.data.begin(), name.data.end()), "rigdrive sim drive");
  for (const NodeKind k : rigdrive::hal::kFixedLayoutRoles) {
    auto v = s.channel(k).upload(0x1018, 1);
    ASSERT_TRUE(v.ok()) << to_string(k) << ": " << v.describe();
    EXPECT_EQ(hal::le_value(v.data), 0x0E5Du);
  }
}

TEST(SimSlaves, StandardAborts) {
  Slaves s;
  EXPECT_EQ(s.channel(NodeKind::drive).upload(0x6502, 1).abort_code, hal::sdo_abort::kNoSubIndex);
  EXPECT_EQ(s.channel(NodeKind::drive).upload(0x2000, 0).abort_code, hal::sdo_abort::kNoObject);
  EXPECT_EQ(s.write(NodeKind::drive, 0x1000, 0, 0, 4).abort_code, hal::sdo_abort::kReadOnly);
  EXPECT_EQ(s.write(NodeKind::drive, obj::kModesOfOperation, 0, 10, 2).abort_code,
            hal::sdo_abort::kTypeLengthHigh);
  EXPECT_EQ(s.write(NodeKind::drive, 0x1017, 0, 100, 1).abort_code, hal::sdo_abort::kTypeLengthLow);
  // Mapping of an enabled PDO, or with a count not 0 first.
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 1, 0x60640020, 4).abort_code,
            hal::sdo_abort::kValueRange);
  ASSERT_TRUE(s.write(NodeKind::drive, 0x1800, 1, 0x80000190, 4).ok());
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 1, 0x60640020, 4).abort_code,
            hal::sdo_abort::kValueRange);
  ASSERT_TRUE(s.write(NodeKind::drive, 0x1A00, 0, 0, 1).ok());
  // Not mappable (0x6072), wrong length, no object.
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 1, 0x60720010, 4).abort_code,
            hal::sdo_abort::kNotMappable);
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 1, 0x60640010, 4).abort_code,
            hal::sdo_abort::kNotMappable);
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 1, 0x50000020, 4).abort_code,
            hal::sdo_abort::kNoObject);
  // More than 64 bits.
  for (uint8_t i = 1; i <= 3; ++i) {
    ASSERT_TRUE(s.write(NodeKind::drive, 0x1A00, i, 0x60640020, 4).ok());
  }
  EXPECT_EQ(s.write(NodeKind::drive, 0x1A00, 0, 3, 1).abort_code, hal::sdo_abort::kPdoLength);
  // A valid PDO keeps its COB-ID; a reserved transmission type is refused.
  EXPECT_EQ(s.write(NodeKind::encoder, 0x1800, 1, 0x1A5, 4).abort_code,
            hal::sdo_abort::kValueRange);
  EXPECT_EQ(s.write(NodeKind::encoder, 0x1800, 2, 0xF1, 1).abort_code, hal::sdo_abort::kValueRange);
  // Target torque beyond its EDS limit.
  EXPECT_EQ(s.write(NodeKind::drive, obj::kTargetTorque, 0, 10001, 2).abort_code,
            hal::sdo_abort::kValueHigh);
}

// The fault commands that make a slave misbehave at run time (plant_sim/nodes/src/faults.cpp):
// an SDO server that stops answering, answers late, aborts one object, or a node that is
// another device (0x1018 product code), which a reset does not undo.
TEST(SimSlaves, SdoFaultCommandsSilenceDelayAbortAndChangeTheIdentity) {
  Slaves s;
  Disturbance d;
  const auto apply = [&](const char* text) {
    FaultCommand c;
    const auto e = parse_fault_command(text, c);
    EXPECT_FALSE(e.has_value()) << text << ": " << e.value_or("");
    return apply_fault(c, s.nodes, d, s.sim, s.bus.now_ns(), 0.0);
  };
  const auto product = [&](NodeKind k) { return s.channel(k).upload(0x1018, 2); };
  ASSERT_TRUE(product(NodeKind::encoder).ok());

  EXPECT_EQ(apply("sdo encoder silent"), "ok");
  const hal::SdoResult silent = product(NodeKind::encoder);
  EXPECT_EQ(silent.abort_code, hal::sdo_abort::kTimeout) << silent.describe();
  EXPECT_EQ(silent.retries, 1);
  EXPECT_TRUE(product(NodeKind::drive).ok()) << "only the encoder";

  // Late: the answer leaves 2 ms after its request (driven by hand: the fake clock only moves
  // when the test moves it).
  EXPECT_EQ(apply("sdo encoder late 2"), "ok");
  hal::SdoMessage rq;  // upload request for 0x1018 sub 2
  rq.kind = hal::SdoKind::initiate;
  rq.upload = true;
  rq.index = 0x1018;
  rq.sub = 2;
  s.master.send(hal::encode_sdo_request(hal::node_id(s.nodes.config().ids, NodeKind::encoder), rq));
  s.serve(s.bus.now_ns());
  EXPECT_TRUE(s.drain().empty()) << "nothing yet";
  s.bus.advance_ns(kMs);
  s.serve(s.bus.now_ns());
  EXPECT_TRUE(s.drain().empty()) << "nothing after 1 ms";
  s.bus.advance_ns(kMs);
  s.serve(s.bus.now_ns());
  const auto late = s.drain();
  ASSERT_EQ(late.size(), 1u) << "the answer after 2 ms";
  EXPECT_EQ(late[0].id, hal::cob_sdo_tx(hal::node_id(s.nodes.config().ids, NodeKind::encoder)));
  EXPECT_EQ(late[0].data[0] & 0xE0, 0x40) << "an upload response";
  EXPECT_EQ(apply("sdo encoder late 50"), "ok");  // beyond the client's 5 ms, twice
  EXPECT_EQ(product(NodeKind::encoder).abort_code, hal::sdo_abort::kTimeout);
  EXPECT_EQ(apply("sdo encoder normal"), "ok");
  EXPECT_TRUE(product(NodeKind::encoder).ok());

  EXPECT_EQ(apply("sdo-abort drive 0x6502"), "ok");
  EXPECT_EQ(s.channel(NodeKind::drive).upload(0x6502, 0).abort_code, hal::sdo_abort::kGeneral);
  EXPECT_TRUE(s.channel(NodeKind::drive).upload(0x6076, 0).ok()) << "other objects as before";
  EXPECT_EQ(apply("sdo-abort drive 0x6060 0x06010002"), "ok");
  EXPECT_EQ(s.write(NodeKind::drive, obj::kModesOfOperation, 0, 10, 1).abort_code, 0x06010002u);
  EXPECT_EQ(apply("sdo-abort drive off"), "ok");
  EXPECT_TRUE(s.write(NodeKind::drive, obj::kModesOfOperation, 0, 10, 1).ok());

  EXPECT_EQ(apply("identity displacement 0x999"), "ok");
  EXPECT_EQ(hal::le_value(product(NodeKind::displacement).data), 0x999u);
  s.nmt(hal::NmtCommand::reset_node);  // a power cycle: still the other device
  (void)s.drain();
  EXPECT_EQ(hal::le_value(product(NodeKind::displacement).data), 0x999u);
  EXPECT_EQ(apply("identity displacement off"), "ok");
  s.nmt(hal::NmtCommand::reset_node);
  (void)s.drain();
  EXPECT_EQ(hal::le_value(product(NodeKind::displacement).data), 0x404u) << "the EDS default";

  // Bad forms are named; in the fixed layout (no SDO server) the commands are refused.
  FaultCommand c;
  for (const char* bad :
       {"sdo encoder", "sdo encoder late", "sdo encoder late x", "sdo nobody silent",
        "sdo-abort drive 0", "sdo-abort drive 0x10000", "identity drive 0", "identity drive"}) {
    EXPECT_TRUE(parse_fault_command(bad, c).has_value()) << bad;
  }
  hal::FakeBus bus;
  hal::FakeEndpoint& end = bus.add_endpoint();
  RigNodes fixed(RigNodesConfig{}, end);
  ASSERT_FALSE(parse_fault_command("sdo drive silent", c).has_value());
  EXPECT_NE(apply_fault(c, fixed, d, end, 0, 0.0).find("need CANopen slaves"), std::string::npos);
}

TEST(SimSlaves, VendorDefaultsSendNoLoopFramesUntilRemapped) {
  Slaves s;
  s.nmt(hal::NmtCommand::start);
  // Defaults: asynchronous TPDOs (0xFE/0xFF) and a disabled TPDO2: nothing answers SYNC.
  for (const auto& f : s.sync()) {
    EXPECT_FALSE(f.id >= 0x180 && f.id < 0x300) << std::hex << f.id;
  }
  s.nmt(hal::NmtCommand::enter_pre_operational);
  for (const auto& p : hal::kRigPdos) s.remap(p);
  s.nmt(hal::NmtCommand::start);
  const auto frames = s.sync();
  int drive1 = 0, drive2 = 0, enc = 0, disp = 0;
  for (const auto& f : frames) {
    hal::Message m;
    if (hal::decode(f, s.nodes.config().ids, m) != hal::DecodeError::ok) continue;
    drive1 += std::holds_alternative<hal::DriveTpdo1>(m);
    drive2 += std::holds_alternative<hal::DriveTpdo2>(m);
    enc += std::holds_alternative<hal::EncoderTpdo>(m);
    disp += std::holds_alternative<hal::DisplacementTpdo>(m);
  }
  EXPECT_EQ(drive1, 1);
  EXPECT_EQ(drive2, 1);
  EXPECT_EQ(enc, 1);
  EXPECT_EQ(disp, 1);
  // Reset communication: the vendor defaults are back.
  s.nmt(hal::NmtCommand::reset_communication);
  EXPECT_EQ(s.nodes.dictionary(NodeKind::drive)->get_unsigned(0x1801, 1), 0x80000290u);
  EXPECT_EQ(s.nodes.dictionary(NodeKind::encoder)->get_unsigned(0x1800, 2), 0xFEu);
}

TEST(SimSlaves, HeartbeatFollows1017) {
  Slaves s;
  auto heartbeats = [&] {
    int n = 0;
    for (const auto& f : s.drain()) n += f.id == hal::cob_heartbeat(s.nodes.config().ids.encoder);
    return n;
  };
  s.bus.advance_ns(1000 * kMs);
  s.serve(s.bus.now_ns());
  EXPECT_EQ(heartbeats(), 0);  // vendor default 0: no heartbeat
  ASSERT_TRUE(s.write(NodeKind::encoder, 0x1017, 0, 50, 2).ok());
  for (int i = 0; i < 10; ++i) {
    s.bus.advance_ns(50 * kMs);
    s.serve(s.bus.now_ns());
  }
  EXPECT_GE(heartbeats(), 9);
}

TEST(SimSlaves, TorqueOnlyInCstScaledByRatedTorque) {
  Slaves s;
  for (const auto& p : hal::kRigPdos) s.remap(p);
  s.nmt(hal::NmtCommand::start);
  auto rpdo = [&](uint16_t cw, int16_t t) {
    s.master.send(hal::encode(hal::DriveRpdo{cw, t}, s.nodes.config().ids));
    s.serve(s.bus.now_ns());
  };
  // Enable: shutdown, switch on, enable operation.
  for (uint16_t cw : {uint16_t{0x06}, uint16_t{0x07}, uint16_t{0x0F}}) rpdo(cw, 0);
  rpdo(0x0F, 500);
  EXPECT_EQ(s.nodes.drive().state(), hal::cia402::State::operation_enabled);
  EXPECT_EQ(s.nodes.applied_torque_nm(), 0.0);  // vendor mode 3 (profile velocity)
  ASSERT_TRUE(s.write(NodeKind::drive, obj::kModesOfOperation, 0, 10, 1).ok());
  rpdo(0x0F, 500);
  // 500 per-mille of the rated 10 mN*m.
  EXPECT_NEAR(s.nodes.applied_torque_nm(), 0.005, 1e-12);
  EXPECT_EQ(s.nodes.dictionary(NodeKind::drive)->get_signed(obj::kModesOfOperationDisplay, 0), 10);
}

}  // namespace
}  // namespace rigdrive::plant::nodes
