// The shipped EDS files (config/eds/), hal/rig.dbc, the codec and the rig's PDO layout
// (rig_layout.hpp) describe the same bus: same COB-IDs, the same objects mapped at the same bits
// with the same sizes and signedness, the same frame lengths. And the EDS defaults are
// vendor-like: no PDO is already what the loop needs, so a master has to remap. The SDO frames of
// the boot (hal/sdo.hpp's codec) decode with the DBC's multiplexed SDO messages, abort codes with
// the standard's text.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <map>

#include "dbc_parser.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/master/node_boot.hpp"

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
  for (NodeRole r : kFixedLayoutRoles) {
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

// The role's name as the DBC writes it (node and message names).
std::string dbc_name(NodeRole r) {
  std::string n(to_string(r));
  n[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(n[0])));
  return n;
}

// The frame carries exactly these signals (the multiplexor and what it selects; names without
// the message prefix) with these raw values.
void expect_sdo_signals(const CanFrame& f, const std::map<std::string, uint64_t>& want) {
  const auto it = dbc().messages.find(f.id);
  ASSERT_NE(it, dbc().messages.end()) << std::hex << f.id;
  const test::DbcMessage& m = it->second;
  EXPECT_EQ(f.dlc, m.dlc);
  std::map<std::string, uint64_t> got;
  for (const test::DbcSignal* s : m.present(f.data)) {
    got[s->name.substr(m.name.size() + 1)] = static_cast<uint64_t>(s->raw(f.data));
  }
  EXPECT_EQ(got, want) << m.name;
}

TEST(EdsDbc, SdoFramesDecodeWithTheDbc) {
  ASSERT_TRUE(dbc().errors.empty()) << dbc().errors.front();
  for (NodeRole r : kFixedLayoutRoles) {
    SCOPED_TRACE(to_string(r));
    const uint8_t id = node_id(kIds, r);
    const auto rx = dbc().messages.find(cob_sdo_rx(id));
    const auto tx = dbc().messages.find(cob_sdo_tx(id));
    ASSERT_NE(rx, dbc().messages.end());
    ASSERT_NE(tx, dbc().messages.end());
    EXPECT_EQ(rx->second.name, "SDOrx_" + dbc_name(r));
    EXPECT_EQ(rx->second.sender, "Master");
    EXPECT_EQ(tx->second.name, "SDOtx_" + dbc_name(r));
    EXPECT_EQ(tx->second.sender, dbc_name(r));
    for (const auto* m : {&rx->second, &tx->second}) {
      ASSERT_NE(m->multiplexor(), nullptr);
      EXPECT_EQ(m->multiplexor()->start_bit, 5);  // the command specifier, CiA 301 7.2.4.3
      EXPECT_EQ(m->multiplexor()->length, 3);
    }
    SdoMessage m;
    // Requests, as the boot sends them.
    m.kind = SdoKind::initiate;
    m.upload = true;
    m.index = 0x1018;
    m.sub = 2;
    expect_sdo_signals(encode_sdo_request(id, m), {{"CCS", 2}, {"UpIndex", 0x1018}, {"UpSub", 2}});
    m = SdoMessage{};
    m.index = 0x1017;
    m.expedited = m.size_indicated = true;
    m.length = 2;
    m.data = {0x64, 0x00};
    expect_sdo_signals(encode_sdo_request(id, m), {{"CCS", 1},
                                                   {"DlExpedited", 1},
                                                   {"DlSizeIndicated", 1},
                                                   {"DlEmptyBytes", 2},
                                                   {"DlIndex", 0x1017},
                                                   {"DlSub", 0},
                                                   {"DlData", 100}});
    m.expedited = false;
    m.size = 18;  // segmented: the size in the data bytes
    expect_sdo_signals(encode_sdo_request(id, m), {{"CCS", 1},
                                                   {"DlExpedited", 0},
                                                   {"DlSizeIndicated", 1},
                                                   {"DlEmptyBytes", 0},
                                                   {"DlIndex", 0x1017},
                                                   {"DlSub", 0},
                                                   {"DlData", 18}});
    m = SdoMessage{};
    m.kind = SdoKind::segment;
    m.toggle = m.last = true;
    m.length = 3;
    m.data = {0x72, 0x69, 0x67};
    expect_sdo_signals(encode_sdo_request(id, m), {{"CCS", 0},
                                                   {"DlSegToggle", 1},
                                                   {"DlSegEmptyBytes", 4},
                                                   {"DlSegLast", 1},
                                                   {"DlSegData", 0x676972}});
    m = SdoMessage{};
    m.kind = SdoKind::segment;
    m.upload = m.toggle = true;
    expect_sdo_signals(encode_sdo_request(id, m), {{"CCS", 3}, {"UpSegToggle", 1}});
    m = SdoMessage{};
    m.kind = SdoKind::abort;
    m.index = 0x6060;
    m.abort_code = sdo_abort::kTimeout;
    expect_sdo_signals(
        encode_sdo_request(id, m),
        {{"CCS", 4}, {"AbortIndex", 0x6060}, {"AbortSub", 0}, {"AbortCode", sdo_abort::kTimeout}});
    // Responses, as the simulator's slaves send them.
    m = SdoMessage{};
    m.upload = m.expedited = m.size_indicated = true;
    m.index = 0x1000;
    m.length = 4;
    m.data = {0x92, 0x01, 0x02, 0x00};
    expect_sdo_signals(encode_sdo_response(id, m), {{"SCS", 2},
                                                    {"UpExpedited", 1},
                                                    {"UpSizeIndicated", 1},
                                                    {"UpEmptyBytes", 0},
                                                    {"UpIndex", 0x1000},
                                                    {"UpSub", 0},
                                                    {"UpData", 0x00020192}});
    m = SdoMessage{};
    m.index = 0x1800;
    m.sub = 1;
    expect_sdo_signals(encode_sdo_response(id, m), {{"SCS", 3}, {"DlIndex", 0x1800}, {"DlSub", 1}});
    m = SdoMessage{};
    m.kind = SdoKind::segment;
    m.upload = true;
    m.length = 7;
    m.data = {1, 2, 3, 4, 5, 6, 7};
    expect_sdo_signals(encode_sdo_response(id, m), {{"SCS", 0},
                                                    {"UpSegToggle", 0},
                                                    {"UpSegEmptyBytes", 0},
                                                    {"UpSegLast", 0},
                                                    {"UpSegData", 0x07060504030201}});
    m = SdoMessage{};
    m.kind = SdoKind::segment;
    m.toggle = true;
    expect_sdo_signals(encode_sdo_response(id, m), {{"SCS", 1}, {"DlSegToggle", 1}});
    m = SdoMessage{};
    m.kind = SdoKind::abort;
    m.index = 0x6502;
    m.abort_code = sdo_abort::kNoObject;
    expect_sdo_signals(
        encode_sdo_response(id, m),
        {{"SCS", 4}, {"AbortIndex", 0x6502}, {"AbortSub", 0}, {"AbortCode", sdo_abort::kNoObject}});
  }
}

TEST(EdsDbc, SdoAbortCodesCarryTheStandardsTextInTheDbc) {
  namespace a = sdo_abort;
  const uint32_t codes[] = {a::kToggleBit,
                            a::kTimeout,
                            a::kBadCommand,
                            a::kBlockSize,
                            a::kBlockSequence,
                            a::kBlockCrc,
                            a::kOutOfMemory,
                            a::kUnsupportedAccess,
                            a::kWriteOnly,
                            a::kReadOnly,
                            a::kNoObject,
                            a::kNotMappable,
                            a::kPdoLength,
                            a::kParameterIncompatible,
                            a::kInternalIncompatible,
                            a::kHardware,
                            a::kTypeLength,
                            a::kTypeLengthHigh,
                            a::kTypeLengthLow,
                            a::kNoSubIndex,
                            a::kValueRange,
                            a::kValueHigh,
                            a::kValueLow,
                            a::kMaxBelowMin,
                            a::kNoResource,
                            a::kGeneral,
                            a::kStore,
                            a::kStoreLocal,
                            a::kStoreState,
                            a::kNoOd,
                            a::kNoData};
  for (NodeRole r : kFixedLayoutRoles) {
    for (const uint32_t cob : {cob_sdo_rx(node_id(kIds, r)), cob_sdo_tx(node_id(kIds, r))}) {
      const test::DbcMessage& m = dbc().messages.at(cob);
      const test::DbcSignal* s = m.signal(m.name + "_AbortCode");
      ASSERT_NE(s, nullptr) << m.name;
      EXPECT_EQ(s->values.size(), std::size(codes)) << m.name;
      for (const uint32_t c : codes) {
        ASSERT_EQ(s->values.count(c), 1u) << m.name << std::hex << " 0x" << c;
        EXPECT_EQ(s->values.at(c), sdo_abort_text(c)) << m.name;
      }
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
  for (NodeRole r : kFixedLayoutRoles) {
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
