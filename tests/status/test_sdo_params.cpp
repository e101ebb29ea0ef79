// The typed parameters of sdo_read / sdo_write (daemon/status/src/sdo_params.cpp): node, index,
// sub in decimal or hex with ranges, strict keys, values encoded to the object's width and sign
// (refused with the range when they do not fit), and decoded back for the reply.
#include <gtest/gtest.h>

#include <rigdrive/daemon/sdo_params.hpp>

namespace rd = rigdrive::daemon;
using nlohmann::json;

namespace {

std::vector<uint8_t> bytes_of(const char* type, const json& value) {
  const auto t = rd::sdo_value_type(type);
  EXPECT_TRUE(t) << type;
  auto r = rd::encode_sdo_value(*t, value);
  if (auto* e = std::get_if<std::string>(&r)) {
    ADD_FAILURE() << type << " " << value.dump() << ": " << *e;
    return {};
  }
  return std::get<std::vector<uint8_t>>(r);
}

std::string refusal(const char* type, const json& value) {
  auto r = rd::encode_sdo_value(*rd::sdo_value_type(type), value);
  if (auto* e = std::get_if<std::string>(&r)) return *e;
  return "";
}

std::string param_error(const json& params, bool write) {
  auto r = rd::parse_sdo_params(params, write);
  if (auto* e = std::get_if<std::string>(&r)) return *e;
  return "";
}

}  // namespace

TEST(SdoParams, IntegersInDecimalAndHexWithinTheirRange) {
  EXPECT_EQ(rd::parse_sdo_integer("0x6060", 0, 0xFFFF), 0x6060);
  EXPECT_EQ(rd::parse_sdo_integer("0X1a", 0, 0xFF), 0x1A);
  EXPECT_EQ(rd::parse_sdo_integer("24672", 0, 0xFFFF), 24672);
  EXPECT_EQ(rd::parse_sdo_integer("010", 0, 0xFF), 10) << "decimal, not octal";
  EXPECT_EQ(rd::parse_sdo_integer("-3", -10, 10), -3);
  for (const char* bad : {"", "0x", "0x10000", "65536", "-0x3", "12a", " 1", "1 ", "+1", "-"})
    EXPECT_FALSE(rd::parse_sdo_integer(bad, 0, 0xFFFF)) << bad;
  EXPECT_FALSE(rd::parse_sdo_integer("99999999999999999999", 0, 0xFFFF));
}

TEST(SdoParams, NodeIsARoleOrAnIdOneTo127) {
  EXPECT_EQ(std::get<rd::SdoNodeRef>(rd::parse_sdo_node("drive")).role, "drive");
  EXPECT_EQ(std::get<rd::SdoNodeRef>(rd::parse_sdo_node("0x20")).node_id, 0x20);
  EXPECT_EQ(std::get<rd::SdoNodeRef>(rd::parse_sdo_node("48")).node_id, 48);
  for (const char* bad : {"0", "128", "Drive", "motor", "", "-1"}) {
    auto r = rd::parse_sdo_node(bad);
    ASSERT_TRUE(std::holds_alternative<std::string>(r)) << bad;
    EXPECT_NE(std::get<std::string>(r).find("node must be drive, encoder, displacement"),
              std::string::npos);
  }
}

TEST(SdoParams, RequestParamsAreStrictAndNameTheKey) {
  auto ok = rd::parse_sdo_params({{"node", "drive"}, {"index", "0x6060"}, {"sub", 0}}, false);
  ASSERT_TRUE(std::holds_alternative<rd::SdoParams>(ok)) << std::get<std::string>(ok);
  const auto& p = std::get<rd::SdoParams>(ok);
  EXPECT_EQ(p.node.role, "drive");
  EXPECT_EQ(p.index, 0x6060);
  EXPECT_EQ(p.sub, 0);
  EXPECT_FALSE(p.type);
  auto by_id = rd::parse_sdo_params({{"node", 16}, {"index", 4096}, {"sub", "0x01"}}, false);
  ASSERT_TRUE(std::holds_alternative<rd::SdoParams>(by_id));
  EXPECT_EQ(std::get<rd::SdoParams>(by_id).node.node_id, 16);

  EXPECT_EQ(param_error({{"index", 1}, {"sub", 0}}, false), "node: missing");
  EXPECT_EQ(param_error({{"node", "drive"}, {"sub", 0}}, false), "index: missing");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1}}, false), "sub: missing");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1}, {"sub", 300}}, false),
            "sub: must be 0..255 (decimal or 0x hex), got '300'");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", "0x10000"}, {"sub", 0}}, false),
            "index: must be 0..65535 (decimal or 0x hex), got '0x10000'");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1.5}, {"sub", 0}}, false),
            "index: must be 0..65535 (decimal or 0x hex), got 1.5");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1}, {"sub", 0}, {"subindex", 1}}, false),
            "subindex: unknown key");
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1}, {"sub", 0}}, true), "value: missing");
  EXPECT_EQ(
      param_error({{"node", "drive"}, {"index", 1}, {"sub", 0}, {"value", json::array()}}, true),
      "value: must be a number or a string, got array");
  EXPECT_NE(param_error({{"node", "drive"}, {"index", 1}, {"sub", 0}, {"type", "u9"}}, false)
                .find("type: unknown type 'u9' (known: u8, u16"),
            std::string::npos);
  EXPECT_NE(param_error({{"node", true}, {"index", 1}, {"sub", 0}}, false).find("node: must be"),
            std::string::npos);
  // A read takes no value: refused as an unknown key.
  EXPECT_EQ(param_error({{"node", "drive"}, {"index", 1}, {"sub", 0}, {"value", 1}}, false),
            "value: unknown key");
}

TEST(SdoParams, ValuesAreEncodedToTheTypesWidthLittleEndian) {
  EXPECT_EQ(bytes_of("u8", 255), (std::vector<uint8_t>{0xFF}));
  EXPECT_EQ(bytes_of("u16", "0x1234"), (std::vector<uint8_t>{0x34, 0x12}));
  EXPECT_EQ(bytes_of("u32", "100"), (std::vector<uint8_t>{100, 0, 0, 0}));
  EXPECT_EQ(bytes_of("u64", "18446744073709551615"), std::vector<uint8_t>(8, 0xFF));
  EXPECT_EQ(bytes_of("i8", -3), (std::vector<uint8_t>{0xFD}));
  EXPECT_EQ(bytes_of("i8", "0xFD"), (std::vector<uint8_t>{0xFD})) << "hex: the bit pattern";
  EXPECT_EQ(bytes_of("i16", "-32768"), (std::vector<uint8_t>{0x00, 0x80}));
  EXPECT_EQ(bytes_of("i24", -1), (std::vector<uint8_t>{0xFF, 0xFF, 0xFF}));
  EXPECT_EQ(bytes_of("i64", "-9223372036854775808"),
            (std::vector<uint8_t>{0, 0, 0, 0, 0, 0, 0, 0x80}));
  EXPECT_EQ(bytes_of("r32", 1.0), (std::vector<uint8_t>{0x00, 0x00, 0x80, 0x3F}));
  EXPECT_EQ(bytes_of("r64", "-2"), (std::vector<uint8_t>{0, 0, 0, 0, 0, 0, 0, 0xC0}));
  EXPECT_EQ(bytes_of("str", "EPOS4"), (std::vector<uint8_t>{'E', 'P', 'O', 'S', '4'}));
  EXPECT_EQ(bytes_of("hex", "01 a0:FF"), (std::vector<uint8_t>{0x01, 0xA0, 0xFF}));
}

TEST(SdoParams, ValuesThatDoNotFitAreRefusedWithTheRange) {
  EXPECT_EQ(refusal("u8", 256), "value '256' does not fit u8 (0..255)");
  EXPECT_EQ(refusal("u8", -1), "value '-1' does not fit u8 (0..255)");
  EXPECT_EQ(refusal("i8", 128), "value '128' does not fit i8 (-128..127, or 0x hex)");
  EXPECT_EQ(refusal("i8", "-129"), "value '-129' does not fit i8 (-128..127, or 0x hex)");
  EXPECT_EQ(refusal("i8", "0x100"), "value '0x100' does not fit i8 (-128..127, or 0x hex)");
  EXPECT_EQ(refusal("u16", "ten"), "value 'ten' does not fit u16 (0..65535)");
  EXPECT_EQ(refusal("u32", 1.5), "value '1.5' does not fit u32 (0..4294967295)");
  EXPECT_EQ(refusal("u64", "18446744073709551616"),
            "value '18446744073709551616' does not fit u64 (0..18446744073709551615)");
  EXPECT_EQ(refusal("r32", "1e40"), "value \"1e40\" is not a finite r32 number");
  EXPECT_EQ(refusal("r64", "nan"), "value \"nan\" is not a finite r64 number");
  EXPECT_EQ(refusal("str", 5), "value must be a string for str");
  EXPECT_EQ(refusal("str", ""), "value must not be empty");
  EXPECT_EQ(refusal("hex", "0g"), "value '0g' is not hex digits");
  EXPECT_EQ(refusal("hex", "abc"), "value 'abc' is not a whole number of hex bytes");
  EXPECT_EQ(refusal("str", std::string(257, 'x')), "value is 257 bytes; at most 256 are written");
}

TEST(SdoParams, ValuesAreDecodedForTheReply) {
  const auto i8 = rd::sdo_value_type("i8");
  const uint8_t fd[] = {0xFD};
  EXPECT_EQ(rd::decode_sdo_value(i8, fd)["value"], -3);
  EXPECT_EQ(rd::decode_sdo_value(i8, fd)["hex"], "FD");
  const uint8_t two[] = {0x5D, 0x0E};
  EXPECT_EQ(rd::decode_sdo_value(rd::sdo_value_type("u16"), two)["value"], 0x0E5D);
  const json wrong = rd::decode_sdo_value(i8, two);
  EXPECT_TRUE(wrong["value"].is_null());
  EXPECT_EQ(wrong["size_error"], "the node sent 2 bytes, i8 has 1");
  EXPECT_EQ(rd::decode_sdo_value(std::nullopt, two)["value"], 0x0E5D) << "raw: unsigned";
  const uint8_t text[] = {'r', 'i', 'g', 0};
  EXPECT_EQ(rd::decode_sdo_value(rd::sdo_value_type("str"), text)["value"], "rig");
  const uint8_t one_f[] = {0x00, 0x00, 0x80, 0x3F};
  EXPECT_EQ(rd::decode_sdo_value(rd::sdo_value_type("r32"), one_f)["value"], 1.0);
  const uint8_t nine[9] = {};
  EXPECT_TRUE(rd::decode_sdo_value(std::nullopt, nine)["value"].is_null());
  EXPECT_EQ(rd::decode_sdo_value(std::nullopt, nine)["bytes"], 9);
}
