// The signal map (hal/codec/signal_map.hpp): the rigdrive presets plan exactly the fixed layout
// the codec, the DBC and the EDS files describe; the table decodes what the fixed codec encodes
// with its scaling; presets for CiA 406 / 404 / 401 pack as the standards' objects are sized;
// device units come from the device's objects; the gearbox turns motor units into the string's;
// and every bad map is refused with the signal, the node and the object named.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "rigdrive/hal/codec/signal_map.hpp"
#include "rigdrive/hal/codec/signal_map_json.hpp"

namespace rigdrive::hal {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

PdoPlan plan_of(const SignalMap& m, NodeSet nodes = {},
                const PdoCounts& counts = kDefaultPdoCounts) {
  auto r = plan_pdos(m, nodes, counts);
  if (const auto* e = std::get_if<std::string>(&r)) ADD_FAILURE() << *e;
  return std::get_if<PdoPlan>(&r) ? std::get<PdoPlan>(r) : PdoPlan{};
}

std::string error_of(const SignalMap& m, NodeSet nodes = {}) {
  if (auto e = validate(m, nodes)) return *e;
  auto r = plan_pdos(m, nodes);
  if (const auto* e = std::get_if<std::string>(&r)) return *e;
  return "";
}

TEST(SignalMap, TheRigdrivePresetsPlanExactlyTheFixedLayout) {
  const PdoPlan plan = plan_of(rigdrive_signal_map());
  ASSERT_EQ(plan.count, kRigPdos.size());
  // Same PDOs, though plan order is by node then direction: match each by (role, direction, n).
  for (const PdoLayout& want : kRigPdos) {
    const PdoLayout* got = nullptr;
    for (const PdoLayout& p : plan) {
      if (p.role == want.role && p.transmit == want.transmit && p.number == want.number) got = &p;
    }
    ASSERT_NE(got, nullptr) << to_string(want.role) << " PDO " << int(want.number);
    EXPECT_EQ(got->cob_base, want.cob_base);
    EXPECT_EQ(got->transmission_type, want.transmission_type);
    ASSERT_EQ(got->count, want.count);
    for (uint8_t i = 0; i < want.count; ++i)
      EXPECT_EQ(got->entries[i].mapping_value(), want.entries[i].mapping_value());
  }
  EXPECT_FALSE(validate(rigdrive_signal_map(), NodeSet{}));
}

TEST(SignalMap, ALateralFreeRigHasNoProbesInItsMapOrPlan) {
  const SignalMap m = rigdrive_signal_map(false);
  EXPECT_FALSE(m.has(Signal::rotor_x));
  EXPECT_FALSE(m.nodes().has(NodeRole::displacement));
  EXPECT_EQ(plan_of(m, NodeSet::for_rig(false)).count, kRigPdos.size() - 1);
}

// The probes as two one-channel CiA 404 nodes: x on the displacement node, y on displacement_y,
// each its channel 1 in its own TPDO1 (the predefined COB-ID of its own node id), and the rig has
// the fourth node only where it has lateral motion.
TEST(SignalMap, TheProbesAsTwoNodesEachSendTheirOwnChannel) {
  SignalMap m = rigdrive_signal_map();
  ASSERT_FALSE(apply_preset(m, NodeRole::displacement, "cia404-pair"));
  EXPECT_EQ(m[Signal::rotor_y].node, NodeRole::displacement_y);
  const NodeSet nodes = rig_nodes(m, true);
  EXPECT_TRUE(nodes.has(NodeRole::displacement_y));
  EXPECT_FALSE(rig_nodes(m, false).has(NodeRole::displacement_y));
  EXPECT_FALSE(validate(m, NodeSet::allowed(true)).has_value());
  EXPECT_TRUE(validate(m, NodeSet::allowed(false)).has_value()) << "no probes without lateral";
  const PdoPlan plan = plan_of(m, nodes);
  const PdoLayout* x = nullptr;
  const PdoLayout* y = nullptr;
  for (const PdoLayout& p : plan) {
    if (p.role == NodeRole::displacement) x = &p;
    if (p.role == NodeRole::displacement_y) y = &p;
  }
  ASSERT_TRUE(x && y);
  ASSERT_EQ(x->count, 1);
  ASSERT_EQ(y->count, 1);
  EXPECT_EQ(x->entries[0].mapping_value(), 0x91300120u);
  EXPECT_EQ(y->entries[0].mapping_value(), 0x91300120u);
  EXPECT_EQ(y->number, 1);
  NodeIds ids;
  ids.displacement_y = 0x31;
  const SignalTable t(m, plan, ids);
  EXPECT_NE(t.rx_slot(0x1B0), t.rx_slot(0x1B1));
  EXPECT_EQ(t.slot_of(Signal::rotor_y), t.rx_slot(0x1B1));
  SignalMap a401 = rigdrive_signal_map();
  ASSERT_FALSE(apply_preset(a401, NodeRole::displacement, "cia401-pair"));
  EXPECT_EQ(a401[Signal::rotor_y].node, NodeRole::displacement_y);
  EXPECT_EQ(a401[Signal::rotor_y].sub, 1);
  // displacement_y has no presets of its own: the displacement key's "-pair" sets it.
  EXPECT_NE(apply_preset(m, NodeRole::displacement_y, "cia404")->find("none of its own"),
            std::string::npos);
}

// The rig's roles are the ones its map uses: the drive always, no encoder when encoder is "none",
// no displacement node without lateral motion even if probes were mapped.
TEST(SignalMap, TheRigsNodesAreTheOnesItsMapUses) {
  SignalMap m = rigdrive_signal_map(true);
  EXPECT_EQ(rig_nodes(m, true).mask, NodeSet{}.mask);
  EXPECT_EQ(rig_nodes(m, false).mask, NodeSet::for_rig(false).mask);
  ASSERT_FALSE(apply_preset(m, NodeRole::encoder, "none").has_value());
  const NodeSet no_encoder = rig_nodes(m, true);
  EXPECT_FALSE(no_encoder.has(NodeRole::encoder));
  EXPECT_TRUE(no_encoder.has(NodeRole::drive));
  EXPECT_TRUE(no_encoder.has(NodeRole::displacement));
  EXPECT_EQ(plan_of(m, no_encoder).count, kRigPdos.size() - 1);
  ASSERT_FALSE(apply_preset(m, NodeRole::displacement, "none").has_value());
  EXPECT_EQ(rig_nodes(m, true).mask, NodeSet::without(NodeRole::encoder).mask &
                                         NodeSet::without(NodeRole::displacement).mask);
}

// The table against the fixed codec and its scaling functions, on random counts.
TEST(SignalTable, DecodesWhatTheFixedCodecEncodesWithItsScaling) {
  const NodeIds ids;
  const SignalTable t = rigdrive_signal_table(ids);
  std::mt19937 rng(7);
  std::uniform_int_distribution<int32_t> any;
  for (int k = 0; k < 200; ++k) {
    const int32_t a = any(rng), b = any(rng);
    const auto tq = static_cast<int16_t>(any(rng) % 10000);
    std::array<int64_t, kSignalCount> c{};
    const auto check = [&](const CanFrame& f) {
      const int n = t.rx_slot(f.id);
      ASSERT_NE(n, kNoSlot);
      ASSERT_TRUE(t.unpack(static_cast<std::size_t>(n), f, c));
    };
    check(encode(DriveTpdo1{0x0237, a}, ids));
    EXPECT_EQ(c[index(Signal::statusword)], 0x0237);
    EXPECT_DOUBLE_EQ(t.to_si(Signal::drive_position, c[index(Signal::drive_position)]),
                     scaling::counts_to_rad(a));
    check(encode(DriveTpdo2{b, tq}, ids));
    EXPECT_DOUBLE_EQ(t.to_si(Signal::drive_velocity, c[index(Signal::drive_velocity)]),
                     scaling::counts_per_s_to_radps(b));
    EXPECT_EQ(c[index(Signal::torque_actual)], tq);
    check(encode(EncoderTpdo{a, b}, ids));
    EXPECT_DOUBLE_EQ(t.to_si(Signal::stator_angle, c[index(Signal::stator_angle)]),
                     scaling::counts_to_rad(a));
    EXPECT_DOUBLE_EQ(t.to_si(Signal::stator_rate, c[index(Signal::stator_rate)]),
                     scaling::counts_per_s_to_radps(b));
    check(encode(DisplacementTpdo{a, b}, ids));
    EXPECT_DOUBLE_EQ(t.to_si(Signal::rotor_x, c[index(Signal::rotor_x)]), scaling::nm_to_metres(a));
    EXPECT_DOUBLE_EQ(t.to_si(Signal::rotor_y, c[index(Signal::rotor_y)]), scaling::nm_to_metres(b));
    // The RPDO the table packs is the codec's DriveRpdo.
    std::array<int64_t, kSignalCount> out{};
    out[index(Signal::controlword)] = 0x000F;
    out[index(Signal::target_torque)] = tq;
    const CanFrame f = t.pack_tx(out);
    EXPECT_EQ(f.id, cob_rpdo1(ids.drive));
    const CanFrame want = encode(DriveRpdo{0x000F, tq}, ids);
    ASSERT_EQ(f.dlc, want.dlc);
    for (int i = 0; i < f.dlc; ++i) EXPECT_EQ(f.data[i], want.data[i]);
  }
  std::array<int64_t, kSignalCount> c{};
  CanFrame short_frame = encode(EncoderTpdo{1, 2}, ids);
  short_frame.dlc = 7;
  EXPECT_FALSE(t.unpack(static_cast<std::size_t>(t.rx_slot(short_frame.id)), short_frame, c));
}

TEST(SignalMap, Cia406AndCia404PresetsPackTheStandardsObjects) {
  SignalMap m = rigdrive_signal_map();
  ASSERT_FALSE(apply_preset(m, NodeRole::encoder, "cia406"));
  ASSERT_FALSE(apply_preset(m, NodeRole::displacement, "cia404"));
  ASSERT_EQ(error_of(m), "");
  const PdoPlan plan = plan_of(m);
  const PdoLayout* enc = nullptr;
  const PdoLayout* probes = nullptr;
  for (const PdoLayout& p : plan) {
    if (p.role == NodeRole::encoder) enc = &p;
    if (p.role == NodeRole::displacement) probes = &p;
  }
  ASSERT_TRUE(enc && probes);
  ASSERT_EQ(enc->count, 2);
  EXPECT_EQ(enc->entries[0].mapping_value(), 0x60040020u);  // position value, 32 bits
  EXPECT_EQ(enc->entries[1].mapping_value(), 0x60300110u);  // speed value sub 1, 16 bits
  EXPECT_EQ(probes->entries[0].mapping_value(), 0x91300120u);
  EXPECT_EQ(probes->entries[1].mapping_value(), 0x91300220u);
  const SignalTable t(m, plan, NodeIds{});
  EXPECT_EQ(t.rx(static_cast<std::size_t>(t.slot_of(Signal::stator_angle))).dlc, 6);
  // An UNSIGNED32 position is not sign-extended; an INTEGER16 speed is.
  CanFrame f;
  f.id = 0x1A0;
  f.dlc = 6;
  f.data = {0xFF, 0xFF, 0xFF, 0xFF, 0xFE, 0xFF, 0, 0};
  std::array<int64_t, kSignalCount> c{};
  ASSERT_TRUE(t.unpack(static_cast<std::size_t>(t.rx_slot(0x1A0)), f, c));
  EXPECT_EQ(c[index(Signal::stator_angle)], 0xFFFFFFFFll);
  EXPECT_EQ(c[index(Signal::stator_rate)], -2);
}

TEST(SignalMap, BadMapsAreRefusedNamingSignalNodeAndObject) {
  const auto with = [](auto change) {
    SignalMap m = rigdrive_signal_map();
    change(m);
    return error_of(m);
  };
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::statusword] = {}; }),
            "statusword: not mapped (the drive needs it)");
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::rotor_x].scale = 0.0; }),
            "rotor_x (displacement 0x2100sub0): scale 0.000000 is not a finite non-zero number");
  EXPECT_NE(with([](SignalMap& m) { m[Signal::rotor_x].scale = NAN; }).find("rotor_x"),
            std::string::npos);
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::stator_angle].type = DataType::real32; }),
            "stator_angle (encoder 0x2000sub0): type REAL32 does not fit a signal "
            "(INTEGER8/16/32 or UNSIGNED8/16/32)");
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::statusword].type = DataType::integer16; }),
            "statusword (drive 0x6041sub0): type INTEGER16, a CiA 402 statusword is UNSIGNED16");
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::rotor_y].index = obj::kRotorX; }),
            "rotor_y (displacement 0x2100sub0): the same object as rotor_x");
  EXPECT_EQ(
      with([](SignalMap& m) { m[Signal::stator_rate].device_unit = DeviceUnit::cia404_value; }),
      "stator_rate (encoder 0x2001sub0): device unit cia404-value is not one of stator_rate");
  EXPECT_EQ(with([](SignalMap& m) { m[Signal::target_torque].node = NodeRole::encoder; }),
            "target_torque (encoder 0x6071sub0): must be on the drive node, not the encoder");
  SignalMap m = rigdrive_signal_map();
  EXPECT_EQ(error_of(m, NodeSet::for_rig(false)),
            "rotor_x (displacement 0x2100sub0): the rig has no displacement node");
  // Four 32-bit signals on a node with one TPDO do not fit.
  m[Signal::rotor_x].node = m[Signal::rotor_y].node = NodeRole::encoder;
  m[Signal::rotor_x].index = 0x2102;
  m[Signal::rotor_y].index = 0x2103;
  PdoCounts one_tpdo;
  one_tpdo.tpdos[index(NodeRole::encoder)] = 1;
  const auto r = plan_pdos(m, NodeSet{}, one_tpdo);
  ASSERT_TRUE(std::holds_alternative<std::string>(r));
  EXPECT_EQ(std::get<std::string>(r),
            "encoder: the map needs more than its 1 TPDOs (at rotor_x (encoder 0x2102sub0))");
}

TEST(DeviceScale, ComesFromTheProfilesObjects) {
  SignalMap m = rigdrive_signal_map();
  ASSERT_FALSE(apply_preset(m, NodeRole::encoder, "cia406"));
  ASSERT_FALSE(apply_preset(m, NodeRole::displacement, "cia404"));
  ASSERT_FALSE(apply_preset(m, NodeRole::drive, "cia402"));
  std::map<std::pair<uint16_t, uint8_t>, uint64_t> od{
      {{0x6001, 0}, 16384}, {{0x608F, 1}, 4096},        {{0x608F, 2}, 1},
      {{0x6076, 0}, 250},   {{0x6131, 1}, 0xFD010000u},  // mm
      {{0x6132, 1}, 3}};
  const ReadObject read = [&](uint16_t i, uint8_t s) -> std::optional<uint64_t> {
    const auto it = od.find({i, s});
    if (it == od.end()) return std::nullopt;
    return it->second;
  };
  const auto scale = [&](Signal s) {
    const auto r = device_scale(m[s], read);
    if (std::holds_alternative<std::string>(r)) return -1.0;
    return std::get<double>(r);
  };
  EXPECT_DOUBLE_EQ(scale(Signal::stator_angle), kTwoPi / 16384);
  EXPECT_DOUBLE_EQ(scale(Signal::stator_rate), kTwoPi / 16384);
  EXPECT_DOUBLE_EQ(scale(Signal::drive_position), kTwoPi / 4096);
  EXPECT_DOUBLE_EQ(scale(Signal::torque_actual), 0.25 / 1000);
  EXPECT_NEAR(scale(Signal::rotor_x), 1e-6, 1e-21);  // 10^-3 m with 3 decimals: 1 um per count
  EXPECT_EQ(scale(Signal::rotor_y), -1.0) << "channel 2's unit was never read";
  const auto error = [&](Signal s) {
    const auto r = device_scale(m[s], read);
    return std::holds_alternative<std::string>(r) ? std::get<std::string>(r) : "";
  };
  EXPECT_EQ(error(Signal::rotor_y), "0x6131sub2 (physical unit): not read");
  od[{0x6001, 0}] = 0;
  EXPECT_EQ(error(Signal::stator_angle), "0x6001sub0 (measuring units per revolution) is 0");
  od[{0x6131, 1}] = 0x00020000u;  // kilogram
  EXPECT_EQ(error(Signal::rotor_x),
            "0x6131sub1 (physical unit) 0x00020000 is not metre (CiA 303-2 unit 0x01 in byte 2)");
}

// Motor turns per string turn 10, efficiency 0.9: the string turns 10 times slower than the
// count says, and takes 9 times the motor's torque.
// The pure core both the boot and the simulated devices use: each problem by name, no scale.
TEST(DeviceScale, TheUnitValuesGiveTheScaleOrTheProblem) {
  EXPECT_DOUBLE_EQ(scale_from_unit_values(DeviceUnit::cia402_velocity, {1u << 20, 3}).scale,
                   3 * kTwoPi / (1u << 20));
  EXPECT_EQ(scale_from_unit_values(DeviceUnit::cia402_position, {4096, 0}).problem,
            UnitProblem::second_is_zero);
  EXPECT_EQ(scale_from_unit_values(DeviceUnit::cia402_torque, {0, 0}).problem,
            UnitProblem::first_is_zero);
  EXPECT_EQ(scale_from_unit_values(DeviceUnit::cia404_value, {0xFA010000u, 10}).problem,
            UnitProblem::too_many_digits);
  EXPECT_NEAR(scale_from_unit_values(DeviceUnit::cia404_value, {0xFA010000u, 0}).scale, 1e-6,
              1e-21);  // micrometre, no decimals
  EXPECT_EQ(scale_from_unit_values(DeviceUnit::cia404_value, {0xFA010000u, 0}).problem,
            UnitProblem::none);
  EXPECT_EQ(scale_from_unit_values(DeviceUnit::cia406_speed, {0, 0}).scale, 0.0);
}

TEST(Gear, TurnsTheDrivesUnitsIntoTheStrings) {
  const SignalMap m = rigdrive_signal_map();
  const SignalTable t(m, plan_of(m), NodeIds{}, Gear{10.0, 0.9});
  EXPECT_DOUBLE_EQ(t.scale(Signal::drive_position), m[Signal::drive_position].scale / 10.0);
  EXPECT_DOUBLE_EQ(t.scale(Signal::drive_velocity), m[Signal::drive_velocity].scale / 10.0);
  EXPECT_DOUBLE_EQ(t.scale(Signal::torque_actual), m[Signal::torque_actual].scale * 9.0);
  EXPECT_DOUBLE_EQ(t.scale(Signal::stator_angle), m[Signal::stator_angle].scale);
  SignalTable u = t;
  u.set_device_scale(Signal::drive_position, 1.0);
  EXPECT_DOUBLE_EQ(u.scale(Signal::drive_position), 0.1);
}

TEST(SignalMapJson, PresetsAndEntriesOnTop) {
  const auto j = nlohmann::json::parse(R"({
    "encoder": "cia406", "displacement": "cia401",
    "map": {"rotor_x": {"scale": 2e-7, "sign": -1}, "rotor_y": {"offset": 0.001},
            "stator_rate": {"object": "0x3010", "sub": 0, "type": "INTEGER32", "scale": 1e-6}}})");
  const SignalMap m = parse_signal_map(&j, "bus.signals", true);
  EXPECT_EQ(m[Signal::stator_angle].index, 0x6004);
  EXPECT_EQ(m[Signal::stator_rate].index, 0x3010);
  EXPECT_EQ(m[Signal::stator_rate].device_unit, DeviceUnit::none) << "a number replaces the unit";
  EXPECT_EQ(m[Signal::rotor_x].sign, -1);
  EXPECT_DOUBLE_EQ(m[Signal::rotor_x].scale, 2e-7);
  EXPECT_DOUBLE_EQ(m[Signal::rotor_y].offset, 0.001);
  EXPECT_EQ(m[Signal::rotor_y].index, 0x6401);
  EXPECT_EQ(error_of(m), "");
  const auto none = nlohmann::json::parse(R"({"encoder": "none", "map": {"rotor_y": null}})");
  const SignalMap n = parse_signal_map(&none, "bus.signals", true);
  EXPECT_FALSE(n.has(Signal::stator_angle));
  EXPECT_FALSE(n.has(Signal::rotor_y));
  EXPECT_TRUE(n.has(Signal::rotor_x));
  EXPECT_FALSE(parse_signal_map(nullptr, "bus.signals", false).has(Signal::rotor_x));
}

TEST(SignalMapJson, BadSectionsNameTheKey) {
  const auto error = [](const char* text) -> std::string {
    const auto j = nlohmann::json::parse(text);
    try {
      (void)parse_signal_map(&j, "bus.signals", true);
    } catch (const SignalMapError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(
      error(R"({"encoder": "cia999"})"),
      "bus.signals.encoder: unknown encoder preset \"cia999\" (presets: rigdrive, cia406, none)");
  EXPECT_EQ(error(R"({"encodr": "cia406"})"), "bus.signals.encodr: unknown key");
  EXPECT_EQ(
      error(R"({"map": {"bit_speed": {}}})").rfind("bus.signals.map.bit_speed: unknown signal", 0),
      0u);
  EXPECT_EQ(error(R"({"map": {"rotor_x": {"scale": 0}}})"),
            "bus.signals.map.rotor_x.scale: must be a finite non-zero number, got 0");
  EXPECT_EQ(error(R"({"map": {"rotor_x": {"type": "REAL32"}}})"),
            "bus.signals.map.rotor_x.type: \"REAL32\" is not INTEGER8/16/32 or UNSIGNED8/16/32");
  EXPECT_EQ(error(R"({"map": {"rotor_x": {"object": "0x1G00"}}})"),
            "bus.signals.map.rotor_x.object: \"0x1G00\" is not an object index (0x0001..0xFFFF)");
  EXPECT_EQ(error(R"({"map": {"rotor_x": {"sign": 0}}})"),
            "bus.signals.map.rotor_x.sign: must be 1 or -1");
  EXPECT_EQ(error(R"({"map": {"rotor_x": {"scal": 1}}})"),
            "bus.signals.map.rotor_x.scal: unknown key");
  EXPECT_EQ(error(R"({"encoder": "none", "map": {"stator_angle": {"scale": 1e-6}}})"),
            "bus.signals.map.stator_angle: stator_angle is not in the presets: give node, object, "
            "sub and type");
}

}  // namespace
}  // namespace rigdrive::hal
