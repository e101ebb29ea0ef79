// One source of truth: hal/rig.dbc, read by an independent parser, decodes every frame the codec
// encodes to the same physical values, with the same DLCs and the same accepted ranges.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <limits>
#include <random>
#include <set>

#include "dbc_parser.hpp"
#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/protocol.hpp"

namespace rigdrive::hal {
namespace {

using test::Dbc;
using test::DbcMessage;

constexpr NodeIds kIds{};

const Dbc& dbc() {
  static const Dbc d = Dbc::load(RIGDRIVE_DBC_FILE);
  return d;
}

const DbcMessage& msg(uint32_t id) {
  static const DbcMessage none;
  auto it = dbc().messages.find(id);
  EXPECT_NE(it, dbc().messages.end()) << "no BO_ for id 0x" << std::hex << id;
  return it == dbc().messages.end() ? none : it->second;
}

double phys(const CanFrame& f, const std::string& signal) {
  const DbcMessage& m = msg(f.id);
  EXPECT_EQ(static_cast<int>(f.dlc), m.dlc) << m.name;
  const auto* s = m.signal(signal);
  EXPECT_NE(s, nullptr) << signal;
  return s ? s->physical(f.data) : std::nan("");
}

bool in_dbc_range(const CanFrame& f, const std::string& signal) {
  const auto* s = msg(f.id).signal(signal);
  if (!s) return false;
  const double v = s->physical(f.data);
  const double tol = 1e-9 * std::max(std::abs(s->min), std::abs(s->max));
  bool ok = v >= s->min - tol && v <= s->max + tol;
  if (!s->values.empty()) ok = ok && s->values.count(s->raw(f.data)) == 1;
  return ok;
}

TEST(Dbc, ParsesCleanly) {
  EXPECT_TRUE(dbc().errors.empty()) << dbc().errors.front();
  EXPECT_EQ(dbc().messages.size(), 21u);  // 15 of the codec, 6 SDO (test_eds_dbc.cpp)
}

TEST(Dbc, MessageSetAndLengthsMatchTheCodec) {
  // Every frame the codec produces for the default ids, with its DLC.
  const std::vector<CanFrame> frames = {
      encode(NmtMessage{}),
      encode(SyncMessage{1}),
      encode(EmcyMessage{kIds.master, 0, 0, {}}),
      encode(EmcyMessage{kIds.drive, 0, 0, {}}),
      encode(EmcyMessage{kIds.encoder, 0, 0, {}}),
      encode(EmcyMessage{kIds.displacement, 0, 0, {}}),
      encode(DriveTpdo1{}, kIds),
      encode(DriveTpdo2{}, kIds),
      encode(DriveRpdo{}, kIds),
      encode(EncoderTpdo{}, kIds),
      encode(DisplacementTpdo{}, kIds),
      encode(HeartbeatMessage{kIds.master, NmtState::operational}),
      encode(HeartbeatMessage{kIds.drive, NmtState::operational}),
      encode(HeartbeatMessage{kIds.encoder, NmtState::operational}),
      encode(HeartbeatMessage{kIds.displacement, NmtState::operational}),
      // SDO (hal/sdo.hpp's codec; their signals: EdsDbc.SdoFramesDecodeWithTheDbc).
      encode_sdo_request(kIds.drive, SdoMessage{}),
      encode_sdo_response(kIds.drive, SdoMessage{}),
      encode_sdo_request(kIds.encoder, SdoMessage{}),
      encode_sdo_response(kIds.encoder, SdoMessage{}),
      encode_sdo_request(kIds.displacement, SdoMessage{}),
      encode_sdo_response(kIds.displacement, SdoMessage{}),
  };
  std::set<uint32_t> codec_ids;
  for (const auto& f : frames) {
    codec_ids.insert(f.id);
    const DbcMessage& m = msg(f.id);
    EXPECT_EQ(m.dlc, f.dlc) << m.name;
    for (const auto& s : m.signals) {
      EXPECT_LT(s.last_byte(), m.dlc) << s.name << " does not fit in " << m.name;
      EXPECT_TRUE(s.little_endian) << s.name << ": CANopen is little-endian";
    }
  }
  std::set<uint32_t> dbc_ids;
  for (const auto& [id, m] : dbc().messages) dbc_ids.insert(id);
  EXPECT_EQ(codec_ids, dbc_ids);
}

TEST(Dbc, SensorAndDrivePdosDecodeToTheCodecsPhysicalValues) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int32_t> any32(std::numeric_limits<int32_t>::min(),
                                               std::numeric_limits<int32_t>::max());
  std::uniform_int_distribution<int32_t> vel(-scaling::kMaxVelocityCountsPerS,
                                             scaling::kMaxVelocityCountsPerS);
  std::uniform_int_distribution<int32_t> disp(-scaling::kMaxDisplacementNm,
                                              scaling::kMaxDisplacementNm);
  std::uniform_int_distribution<int32_t> torque(-scaling::kMaxTorquePermille,
                                                scaling::kMaxTorquePermille);
  for (int i = 0; i < 500; ++i) {
    const EncoderTpdo e{any32(rng), vel(rng)};
    const CanFrame fe = encode(e, kIds);
    const double q = scaling::kRadPerCount;
    EXPECT_NEAR(phys(fe, "Encoder_ThetaPosition"), scaling::counts_to_rad(e.position_counts),
                1e-12 * std::abs(scaling::counts_to_rad(e.position_counts)) + 1e-15);
    EXPECT_NEAR(phys(fe, "Encoder_ThetaVelocity"),
                scaling::counts_per_s_to_radps(e.velocity_counts_per_s), q * 1e-6);

    const DisplacementTpdo d{disp(rng), disp(rng)};
    const CanFrame fd = encode(d, kIds);
    EXPECT_NEAR(phys(fd, "Displacement_RotorX"), scaling::nm_to_metres(d.x_nm), 1e-15);
    EXPECT_NEAR(phys(fd, "Displacement_RotorY"), scaling::nm_to_metres(d.y_nm), 1e-15);

    const auto t = static_cast<int16_t>(torque(rng));
    const DriveRpdo r{static_cast<uint16_t>(any32(rng) & 0xFFFF), t};
    const CanFrame fr = encode(r, kIds);
    EXPECT_EQ(phys(fr, "Drive_Controlword"), r.controlword);
    EXPECT_NEAR(phys(fr, "Drive_TargetTorque"), scaling::permille_to_torque_nm(t), 1e-15);

    const DriveTpdo2 t2{vel(rng), t};
    const CanFrame f2 = encode(t2, kIds);
    EXPECT_NEAR(phys(f2, "Drive_VelocityActual"),
                scaling::counts_per_s_to_radps(t2.velocity_counts_per_s), q * 1e-6);
    EXPECT_NEAR(phys(f2, "Drive_TorqueActual"), scaling::permille_to_torque_nm(t), 1e-15);

    const DriveTpdo1 t1{cia402::statusword_for(cia402::State::operation_enabled), any32(rng)};
    const CanFrame f1 = encode(t1, kIds);
    EXPECT_EQ(phys(f1, "Drive_Statusword"), t1.statusword);
    EXPECT_NEAR(phys(f1, "Drive_PositionActual"), scaling::counts_to_rad(t1.position_counts),
                1e-12 * std::abs(scaling::counts_to_rad(t1.position_counts)) + 1e-15);
  }
}

std::string dbc_name(std::string_view s) {
  std::string r(s);
  std::replace(r.begin(), r.end(), '-', '_');
  return r;
}

TEST(Dbc, NmtHeartbeatSyncEmcyAgree) {
  for (auto cmd : {NmtCommand::start, NmtCommand::stop, NmtCommand::enter_pre_operational,
                   NmtCommand::reset_node, NmtCommand::reset_communication}) {
    const CanFrame f = encode(NmtMessage{cmd, 0x20});
    const auto* s = msg(0).signal("NMT_Command");
    ASSERT_NE(s, nullptr);
    EXPECT_EQ(s->values.at(s->raw(f.data)), dbc_name(to_string(cmd)));
    EXPECT_EQ(phys(f, "NMT_TargetNode"), 0x20);
  }
  const std::pair<uint8_t, const char*> hb[] = {
      {kIds.master, "Heartbeat_Master_State"},
      {kIds.drive, "Heartbeat_Drive_State"},
      {kIds.encoder, "Heartbeat_Encoder_State"},
      {kIds.displacement, "Heartbeat_Displacement_State"}};
  for (const auto& [node, name] : hb) {
    for (auto st :
         {NmtState::boot_up, NmtState::stopped, NmtState::operational, NmtState::pre_operational}) {
      const CanFrame f = encode(HeartbeatMessage{node, st});
      const auto* s = msg(f.id).signal(name);
      ASSERT_NE(s, nullptr) << name;
      EXPECT_EQ(s->values.at(s->raw(f.data)), dbc_name(to_string(st)));
    }
  }
  for (int c = 1; c <= 240; ++c) {
    EXPECT_EQ(phys(encode(SyncMessage{static_cast<uint8_t>(c)}), "SYNC_Counter"), c);
  }
  const CanFrame e = encode(EmcyMessage{kIds.drive, 0x8250, 0x11, {1, 2, 3, 4, 5}});
  EXPECT_EQ(phys(e, "EMCY_Drive_ErrorCode"), 0x8250);
  EXPECT_EQ(phys(e, "EMCY_Drive_ErrorRegister"), 0x11);
  EXPECT_EQ(phys(e, "EMCY_Drive_Vendor"), 0x0504030201);
}

// Accepted ranges agree: for each ranged signal, the codec accepts exactly the values the DBC
// range (and value table) allows, checked at and just beyond each boundary.
TEST(Dbc, RangesAgreeWithTheDecoderAtEveryBoundary) {
  struct Case {
    CanFrame frame;
    std::string signal;
  };
  std::vector<Case> cases;
  const int32_t V = scaling::kMaxVelocityCountsPerS, X = scaling::kMaxDisplacementNm;
  const int16_t T = scaling::kMaxTorquePermille;
  for (int32_t v : {-V - 1, -V, V, V + 1}) {
    cases.push_back({encode(EncoderTpdo{0, v}, kIds), "Encoder_ThetaVelocity"});
    cases.push_back({encode(DriveTpdo2{v, 0}, kIds), "Drive_VelocityActual"});
  }
  for (int32_t x : {-X - 1, -X, X, X + 1}) {
    cases.push_back({encode(DisplacementTpdo{x, 0}, kIds), "Displacement_RotorX"});
    cases.push_back({encode(DisplacementTpdo{0, x}, kIds), "Displacement_RotorY"});
  }
  for (int t : {-T - 1, -T, int{T}, T + 1}) {
    const auto t16 = static_cast<int16_t>(t);
    cases.push_back({encode(DriveRpdo{0, t16}, kIds), "Drive_TargetTorque"});
    cases.push_back({encode(DriveTpdo2{0, t16}, kIds), "Drive_TorqueActual"});
  }
  for (int c : {0, 1, 240, 241, 255}) {
    CanFrame f = encode(SyncMessage{1});
    f.data[0] = static_cast<uint8_t>(c);
    cases.push_back({f, "SYNC_Counter"});
  }
  for (int b = 0; b < 256; ++b) {
    CanFrame n = encode(NmtMessage{});
    n.data[0] = static_cast<uint8_t>(b);
    cases.push_back({n, "NMT_Command"});
    CanFrame t = encode(NmtMessage{});
    t.data[1] = static_cast<uint8_t>(b);
    cases.push_back({t, "NMT_TargetNode"});
    CanFrame h = encode(HeartbeatMessage{kIds.encoder, NmtState::operational});
    h.data[0] = static_cast<uint8_t>(b);
    cases.push_back({h, "Heartbeat_Encoder_State"});
  }
  for (const auto& c : cases) {
    Message m;
    const bool codec_ok = decode(c.frame, kIds, m) == DecodeError::ok;
    EXPECT_EQ(codec_ok, in_dbc_range(c.frame, c.signal))
        << c.signal << " raw " << msg(c.frame.id).signal(c.signal)->raw(c.frame.data);
  }
}

}  // namespace
}  // namespace rigdrive::hal
