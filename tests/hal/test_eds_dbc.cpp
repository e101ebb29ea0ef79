// The shipped EDS files (config/eds/), hal/rig.dbc, the codec and the rig's PDO layout
// (rig_layout.hpp) describe the same bus: same COB-IDs, the same objects mapped at the same bits
// with the same sizes and signedness, the same frame lengths. And the EDS defaults are
// vendor-like: no PDO is already what the loop needs, so a master has to remap.
#include <gtest/gtest.h>

#include <algorithm>

#include "dbc_parser.hpp"
#include "rigdrive/hal/eds.hpp"
#include "rigdrive/hal/master.hpp"
#include "rigdrive/hal/protocol.hpp"
#include "rigdrive/hal/rig_layout.hpp"

namespace rigdrive::hal {
namespace {

constexpr NodeIds kIds{};

const test::Dbc& dbc() {
  static const test::Dbc d = test::Dbc::load(RIGDRIVE_DBC_FILE);
  return d;
}

std::string eds_path(NodeRole r) {
  return std::string(RIGDRIVE_EDS_DIR) + "/rig_" + std::string(to_string(r)) + ".eds";
}

const Eds& eds(NodeRole r) {
  static const std::array<EdsResult, 3> all = {
      load_eds(eds_path(NodeRole::drive), kIds.drive),
      load_eds(eds_path(NodeRole::encoder), kIds.encoder),
      load_eds(eds_path(NodeRole::displacement), kIds.displacement)};
  static const Eds empty;
  const EdsResult& res = all[index(r)];
  EXPECT_TRUE(std::holds_alternative<Eds>(res))
      << (std::holds_alternative<EdsError>(res) ? std::get<EdsError>(res).describe() : "");
  return std::holds_alternative<Eds>(res) ? std::get<Eds>(res) : empty;
}

// The frame the codec produces for a layout entry.
CanFrame codec_frame(const PdoLayout& p) {
  if (p.role == NodeRole::drive && p.transmit && p.number == 1) return encode(DriveTpdo1{}, kIds);
  if (p.role == NodeRole::drive && p.transmit && p.number == 2) return encode(DriveTpdo2{}, kIds);
  if (p.role == NodeRole::drive && !p.transmit) return encode(DriveRpdo{}, kIds);
  if (p.role == NodeRole::encoder) return encode(EncoderTpdo{}, kIds);
  return encode(DisplacementTpdo{}, kIds);
}

TEST(EdsDbc, ShippedEdsFilesParse) {
  for (NodeRole r : kNodeRoles) {
    const EdsResult res = load_eds(eds_path(r), node_id(kIds, r));
    ASSERT_TRUE(std::holds_alternative<Eds>(res)) << std::get<EdsError>(res).describe();
    const Eds& e = std::get<Eds>(res);
    EXPECT_TRUE(e.entry(0x1017, 0)) << to_string(r) << ": heartbeat producer";
    EXPECT_TRUE(e.entry(0x1016, 1)) << to_string(r) << ": heartbeat consumer";
    for (uint8_t s = 1; s <= 4; ++s) EXPECT_TRUE(e.entry(0x1018, s)) << to_string(r);
    EXPECT_EQ(e.unsigned_value(0x1018, 1), e.device.vendor_number) << to_string(r);
    EXPECT_EQ(e.unsigned_value(0x1018, 2), e.device.product_number) << to_string(r);
  }
}

TEST(EdsDbc, EveryLoopPdoAgreesInEdsDbcAndCodec) {
  ASSERT_TRUE(dbc().errors.empty());
  for (const PdoLayout& p : kRigPdos) {
    SCOPED_TRACE(std::string(to_string(p.role)) + (p.transmit ? " TPDO" : " RPDO") +
                 std::to_string(p.number));
    const Eds& e = eds(p.role);
    const uint32_t cob = p.cob_base + node_id(kIds, p.role);
    // COB-ID: EDS default (bit 31 = disabled aside), DBC message id, codec frame id.
    const auto eds_cob = e.unsigned_value(p.comm_index(), 1);
    ASSERT_TRUE(eds_cob);
    EXPECT_EQ(*eds_cob & 0x7FF, cob);
    const CanFrame f = codec_frame(p);
    EXPECT_EQ(f.id, cob);
    const auto it = dbc().messages.find(cob);
    ASSERT_NE(it, dbc().messages.end());
    const test::DbcMessage& m = it->second;
    // Length: mapping bits = DBC DLC = codec DLC.
    EXPECT_EQ(p.total_bits(), static_cast<unsigned>(m.dlc) * 8);
    EXPECT_EQ(f.dlc, m.dlc);
    // Signals in bit order against the mapping entries.
    std::vector<test::DbcSignal> sigs = m.signals;
    std::sort(sigs.begin(), sigs.end(),
              [](const auto& a, const auto& b) { return a.start_bit < b.start_bit; });
    ASSERT_EQ(sigs.size(), p.count);
    unsigned bit = 0;
    for (uint8_t i = 0; i < p.count; ++i) {
      const PdoEntry& pe = p.entries[i];
      SCOPED_TRACE(sigs[i].name);
      const EdsEntry* obj = e.entry(pe.index, pe.sub);
      ASSERT_NE(obj, nullptr) << "object 0x" << std::hex << pe.index << " not in the EDS";
      EXPECT_TRUE(obj->pdo_mapping);
      ASSERT_TRUE(size_of(obj->data_type));
      EXPECT_EQ(*size_of(obj->data_type) * 8, static_cast<std::size_t>(pe.bits));
      EXPECT_EQ(is_signed(obj->data_type), sigs[i].is_signed);
      EXPECT_TRUE(sigs[i].little_endian);
      EXPECT_EQ(static_cast<unsigned>(sigs[i].start_bit), bit);
      EXPECT_EQ(static_cast<unsigned>(sigs[i].length), static_cast<unsigned>(pe.bits));
      // An RPDO's objects must be writable, a TPDO's readable.
      EXPECT_TRUE(p.transmit ? readable(obj->access) : writable(obj->access));
      bit += pe.bits;
    }
  }
}

TEST(EdsDbc, VendorDefaultsAreNotTheLoopsLayout) {
  for (const PdoLayout& p : kRigPdos) {
    SCOPED_TRACE(std::string(to_string(p.role)) + " " + std::to_string(p.comm_index()));
    const Eds& e = eds(p.role);
    bool differs = e.unsigned_value(p.comm_index(), 2) != p.transmission_type ||
                   (e.unsigned_value(p.comm_index(), 1).value_or(0) & 0x80000000u) != 0 ||
                   e.unsigned_value(p.mapping_index(), 0) != p.count;
    for (uint8_t i = 0; i < p.count; ++i) {
      differs = differs || e.unsigned_value(p.mapping_index(), static_cast<uint8_t>(i + 1)) !=
                               p.entries[i].mapping_value();
    }
    EXPECT_TRUE(differs);
  }
  const Eds& d = eds(NodeRole::drive);
  EXPECT_NE(d.unsigned_value(obj::kModesOfOperation, 0), obj::kModeCst);
}

TEST(EdsDbc, DriveIsACiA402DeviceThatSupportsCstAndMatchesTheTorqueScaling) {
  const Eds& d = eds(NodeRole::drive);
  EXPECT_EQ(d.unsigned_value(0x1000, 0).value_or(0) & 0xFFFF, obj::kProfile402);
  EXPECT_NE(d.unsigned_value(obj::kSupportedDriveModes, 0).value_or(0) & obj::kSupportsCst, 0u);
  // 0x6076 in mN*m (CiA 402); the codec's per-mille scaling is relative to it.
  EXPECT_EQ(d.unsigned_value(obj::kRatedTorque, 0),
            static_cast<uint64_t>(scaling::kRatedTorqueNm * 1000.0 + 0.5));
  EXPECT_EQ(d.unsigned_value(obj::kMaxTorque, 0),
            static_cast<uint64_t>(scaling::kMaxTorquePermille));
  ASSERT_TRUE(d.entry(obj::kInterpolationPeriod, 1));
  ASSERT_TRUE(d.entry(obj::kInterpolationPeriod, 2));
  EXPECT_TRUE(is_signed(d.entry(obj::kInterpolationPeriod, 2)->data_type));
}

TEST(EdsForBoot, ShippedFilesHaveEverythingTheBootAndLoopNeed) {
  for (NodeRole r : kNodeRoles) {
    const auto err = check_eds_for_role(eds(r), r);
    EXPECT_FALSE(err) << err->describe();
  }
}

TEST(EdsForBoot, MissingOrUnfitObjectsAreNamedWithFileLineAndObject) {
  Eds d = eds(NodeRole::drive);
  d.entries.erase({obj::kSupportedDriveModes, 0});
  d.objects.erase(obj::kSupportedDriveModes);
  auto err = check_eds_for_role(d, NodeRole::drive);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->object, "0x6502sub0");
  EXPECT_EQ(err->line, 0);
  EXPECT_NE(err->describe().find("rig_drive.eds: object 0x6502sub0: missing"), std::string::npos)
      << err->describe();

  d = eds(NodeRole::drive);
  d.entries.at({obj::kPositionActual, 0}).pdo_mapping = false;
  err = check_eds_for_role(d, NodeRole::drive);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->object, "0x6064sub0");
  EXPECT_EQ(err->line, d.entries.at({obj::kPositionActual, 0}).line);
  EXPECT_GT(err->line, 0);
  EXPECT_NE(err->message.find("PDOMapping=0"), std::string::npos);

  Eds e = eds(NodeRole::encoder);
  e.entries.at({obj::kEncoderRate, 0}).data_type = DataType::integer16;
  err = check_eds_for_role(e, NodeRole::encoder);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->object, "0x2001sub0");
  EXPECT_NE(err->message.find("32-bit"), std::string::npos) << err->message;

  e = eds(NodeRole::encoder);
  e.entries.at({0x1017, 0}).access = Access::ro;
  err = check_eds_for_role(e, NodeRole::encoder);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->object, "0x1017sub0");
  EXPECT_NE(err->message.find("not writable"), std::string::npos);
}

}  // namespace
}  // namespace rigdrive::hal
