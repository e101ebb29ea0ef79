// EDS/DCF reader (CiA 306): object and data types, access, defaults with $NODEID, DCF values,
// and for every kind of bad input an error that names the file, the line and the object.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "rigdrive/hal/canopen/eds.hpp"

namespace rigdrive::hal {
namespace {

// A minimal valid EDS; line numbers below count from its first line.
const std::string kMinimal =
    "[DeviceInfo]\n"                  // 1
    "VendorNumber=0x1234\n"           // 2
    "ProductNumber=42\n"              // 3
    "RevisionNumber=010\n"            // 4  (octal 8)
    "\n"                              // 5
    "[MandatoryObjects]\n"            // 6
    "SupportedObjects=3\n"            // 7
    "1=0x1000\n"                      // 8
    "2=0x1001\n"                      // 9
    "3=0x1018\n"                      // 10
    "; a comment\n"                   // 11
    "[1000]\n"                        // 12
    "ParameterName=Device type\n"     // 13
    "ObjectType=0x7\n"                // 14
    "DataType=0x0007\n"               // 15
    "AccessType=ro\n"                 // 16
    "DefaultValue=0x00020192\n"       // 17
    "[1001]\n"                        // 18
    "ParameterName=Error register\n"  // 19
    "DataType=0x0005\n"               // 20
    "AccessType=RO\n"                 // 21
    "[1018]\n"                        // 22
    "ParameterName=Identity\n"        // 23
    "ObjectType=0x9\n"                // 24
    "SubNumber=2\n"                   // 25
    "[1018sub0]\n"                    // 26
    "ParameterName=Number\n"          // 27
    "DataType=0x0005\n"               // 28
    "AccessType=const\n"              // 29
    "DefaultValue=1\n"                // 30
    "[1018sub1]\n"                    // 31
    "ParameterName=Vendor\n"          // 32
    "DataType=0x0007\n"               // 33
    "AccessType=ro\n"                 // 34
    "DefaultValue=0x1234\n";          // 35

EdsError error_of(const std::string& text) {
  const EdsResult r = parse_eds(text, "test.eds", 0x10);
  EXPECT_TRUE(std::holds_alternative<EdsError>(r)) << "parsed although it should not";
  return std::holds_alternative<EdsError>(r) ? std::get<EdsError>(r) : EdsError{};
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) s.replace(p, from.size(), to);
  return s;
}

TEST(EdsInteger, CiA306Notations) {
  EXPECT_EQ(parse_eds_integer("0x1A", 0), 26);
  EXPECT_EQ(parse_eds_integer("26", 0), 26);
  EXPECT_EQ(parse_eds_integer("032", 0), 26);  // leading 0: octal
  EXPECT_EQ(parse_eds_integer("-3", 0), -3);
  EXPECT_EQ(parse_eds_integer("$NODEID+0x180", 0x10), 0x190);
  EXPECT_EQ(parse_eds_integer("0x200+$NODEID", 0x20), 0x220);
  EXPECT_EQ(parse_eds_integer("$nodeid", 0x7F), 0x7F);
  EXPECT_EQ(parse_eds_integer("0xFFFFFFFFFFFFFFFF", 0), -1);  // bit pattern of UNSIGNED64 max
  EXPECT_FALSE(parse_eds_integer("", 0));
  EXPECT_FALSE(parse_eds_integer("0x", 0));
  EXPECT_FALSE(parse_eds_integer("12a", 0));
  EXPECT_FALSE(parse_eds_integer("08", 0));  // not octal
  EXPECT_FALSE(parse_eds_integer("$NODEID+", 0));
  EXPECT_FALSE(parse_eds_integer("99999999999999999999999", 0));
}

TEST(Eds, ParsesObjectsTypesAccessAndDefaults) {
  const EdsResult r = parse_eds(kMinimal, "test.eds", 0x10);
  ASSERT_TRUE(std::holds_alternative<Eds>(r)) << std::get<EdsError>(r).describe();
  const Eds& e = std::get<Eds>(r);
  EXPECT_EQ(e.device.vendor_number, 0x1234u);
  EXPECT_EQ(e.device.product_number, 42u);
  EXPECT_EQ(e.device.revision_number, 8u);
  ASSERT_TRUE(e.object(0x1018));
  EXPECT_EQ(e.object(0x1018)->type, ObjectType::record);
  EXPECT_EQ(e.object(0x1018)->sub_number, 2);
  EXPECT_EQ(e.object(0x1000)->type, ObjectType::var);
  const EdsEntry* dt = e.entry(0x1000, 0);
  ASSERT_TRUE(dt);
  EXPECT_EQ(dt->data_type, DataType::unsigned32);
  EXPECT_EQ(dt->access, Access::ro);
  EXPECT_EQ(dt->value, (std::vector<uint8_t>{0x92, 0x01, 0x02, 0x00}));
  EXPECT_EQ(dt->line, 12);
  EXPECT_EQ(e.entry(0x1001, 0)->access, Access::ro);  // "RO": case-insensitive
  EXPECT_EQ(e.entry(0x1018, 0)->access, Access::const_);
  EXPECT_EQ(e.unsigned_value(0x1018, 1), 0x1234u);
  EXPECT_FALSE(e.entry(0x1018, 2));
}

TEST(Eds, NodeIdExpansionAndDcfParameterValue) {
  std::string t = kMinimal +
                  "[1400]\nParameterName=RPDO1\nObjectType=0x9\nSubNumber=2\n"
                  "[1400sub0]\nParameterName=n\nDataType=0x0005\nAccessType=const\n"
                  "DefaultValue=1\n"
                  "[1400sub1]\nParameterName=COB-ID\nDataType=0x0007\nAccessType=rw\n"
                  "DefaultValue=$NODEID+0x200\n"
                  "[6060]\nParameterName=Mode\nDataType=0x0002\nAccessType=rw\n"
                  "DefaultValue=-3\nParameterValue=10\nPDOMapping=1\n";
  const EdsResult r = parse_eds(t, "test.dcf", 0x22);
  ASSERT_TRUE(std::holds_alternative<Eds>(r)) << std::get<EdsError>(r).describe();
  const Eds& e = std::get<Eds>(r);
  EXPECT_EQ(e.unsigned_value(0x1400, 1), 0x222u);
  EXPECT_EQ(e.entry(0x6060, 0)->value, (std::vector<uint8_t>{10}));
  EXPECT_TRUE(e.entry(0x6060, 0)->pdo_mapping);
  EXPECT_TRUE(is_signed(e.entry(0x6060, 0)->data_type));
}

TEST(Eds, StringRealAndSignedDefaults) {
  std::string t = kMinimal +
                  "[1008]\nParameterName=Name\nDataType=0x0009\nAccessType=const\n"
                  "DefaultValue=rig drive\n"
                  "[2000]\nParameterName=r\nDataType=0x0008\nAccessType=rw\n"
                  "DefaultValue=1.5\n"
                  "[2001]\nParameterName=s\nDataType=0x0003\nAccessType=rw\n"
                  "DefaultValue=-2\n";
  const EdsResult r = parse_eds(t, "t.eds", 1);
  ASSERT_TRUE(std::holds_alternative<Eds>(r)) << std::get<EdsError>(r).describe();
  const Eds& e = std::get<Eds>(r);
  const std::string name(e.entry(0x1008, 0)->value.begin(), e.entry(0x1008, 0)->value.end());
  EXPECT_EQ(name, "rig drive");
  EXPECT_EQ(e.entry(0x2000, 0)->value, (std::vector<uint8_t>{0x00, 0x00, 0xC0, 0x3F}));  // 1.5f
  EXPECT_EQ(e.entry(0x2001, 0)->value, (std::vector<uint8_t>{0xFE, 0xFF}));
}

// INTEGER64 spans the whole of int64: its lower bound is INT64_MIN itself (computing it as
// -(2^63) overflowed, found by fuzz_eds: tests/fuzz/eds/regressions/).
TEST(Eds, Integer64DefaultsAtBothEnds) {
  const std::string t = kMinimal +
                        "[2002]\nParameterName=lo\nDataType=0x0015\nAccessType=rw\n"
                        "DefaultValue=-9223372036854775808\n"
                        "[2003]\nParameterName=hi\nDataType=0x0015\nAccessType=rw\n"
                        "DefaultValue=0x7FFFFFFFFFFFFFFF\n";
  const EdsResult r = parse_eds(t, "t.eds", 1);
  ASSERT_TRUE(std::holds_alternative<Eds>(r)) << std::get<EdsError>(r).describe();
  const Eds& e = std::get<Eds>(r);
  EXPECT_EQ(e.entry(0x2002, 0)->value,
            (std::vector<uint8_t>{0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80}));
  EXPECT_EQ(e.entry(0x2003, 0)->value,
            (std::vector<uint8_t>{0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x7F}));
  // A sum beyond int64 is no number (it was signed overflow), and says so.
  EXPECT_EQ(parse_eds_integer("0x7FFFFFFFFFFFFFFF+1", 0), std::nullopt);
  EXPECT_EQ(parse_eds_integer("0x7FFFFFFFFFFFFFFF+$NODEID", 1), std::nullopt);
  EXPECT_EQ(parse_eds_integer("-9223372036854775808+-1", 0), std::nullopt);
  EXPECT_EQ(parse_eds_integer("-9223372036854775807+-1", 0), std::numeric_limits<int64_t>::min());
  EXPECT_EQ(parse_eds_integer("-9223372036854775809", 0), std::nullopt);
}

// kMinimal without 0x1018 (section and list entry).
std::string without_identity() {
  std::string t =
      replace(replace(kMinimal, "3=0x1018\n", ""), "SupportedObjects=3", "SupportedObjects=2");
  return t.substr(0, t.find("[1018]"));
}

struct BadCase {
  const char* what;
  std::string text;
  int line;
  std::string object;
  std::string message_part;
};

TEST(Eds, BadInputNamesFileLineAndObject) {
  const BadCase cases[] = {
      {"data type not a number",
       replace(kMinimal, "DataType=0x0007\nAccessType=ro\nDefaultValue=0x0002",
               "DataType=abc\nAccessType=ro\nDefaultValue=0x0002"),
       15, "0x1000", "DataType"},
      {"unknown data type",
       replace(kMinimal, "DataType=0x0005\nAccessType=RO", "DataType=0x0099\nAccessType=RO"), 20,
       "0x1001", "unsupported data type"},
      {"bad access", replace(kMinimal, "AccessType=RO", "AccessType=readonly"), 21, "0x1001",
       "AccessType"},
      {"missing access", replace(kMinimal, "AccessType=RO\n", ""), 18, "0x1001", "AccessType"},
      {"default out of range", replace(kMinimal, "DefaultValue=1\n", "DefaultValue=256\n"), 30,
       "0x1018sub0", "out of range"},
      {"default not a number", replace(kMinimal, "DefaultValue=0x1234\n", "DefaultValue=12x\n"), 35,
       "0x1018sub1", "not a number"},
      {"sub count", replace(kMinimal, "SubNumber=2", "SubNumber=3"), 22, "0x1018", "SubNumber"},
      {"sub without object",
       kMinimal + "[2000sub1]\nParameterName=x\nDataType=0x5\nAccessType=ro\n", 36, "0x2000sub1",
       "without an object"},
      {"duplicate section", kMinimal + "[1000]\n", 36, "[1000]", "duplicate section"},
      {"garbage line", replace(kMinimal, "; a comment", "this is not ini"), 11,
       "[MandatoryObjects]", "not a section"},
      {"unclosed header", replace(kMinimal, "[1001]", "[1001"), 18, "", "closing"},
      {"no DeviceInfo", replace(kMinimal, "[DeviceInfo]", "[Device]"), 0, "[DeviceInfo]",
       "missing section"},
      {"bad vendor number", replace(kMinimal, "VendorNumber=0x1234", "VendorNumber=-1"), 2,
       "[DeviceInfo]", "VendorNumber"},
      {"missing identity", without_identity(), 0, "0x1018", "mandatory"},
  };
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.what);
    const EdsError e = error_of(c.text);
    EXPECT_EQ(e.file, "test.eds");
    EXPECT_EQ(e.line, c.line) << e.describe();
    EXPECT_EQ(e.object, c.object) << e.describe();
    EXPECT_NE(e.message.find(c.message_part), std::string::npos) << e.describe();
  }
}

TEST(Eds, ListedObjectWithoutSection) {
  const std::string t = replace(replace(kMinimal, "3=0x1018", "3=0x1018\n4=0x6060"),
                                "SupportedObjects=3", "SupportedObjects=4");
  const EdsError e = error_of(t);
  EXPECT_EQ(e.line, 11);
  EXPECT_EQ(e.object, "0x6060");
  EXPECT_EQ(e.describe(),
            "test.eds:11: object 0x6060: listed in [MandatoryObjects] but has no section");
}

TEST(Eds, MissingFileIsAnErrorNotACrash) {
  const EdsResult r = load_eds("/nonexistent/dir/x.eds", 1);
  ASSERT_TRUE(std::holds_alternative<EdsError>(r));
  EXPECT_EQ(std::get<EdsError>(r).line, 0);
  EXPECT_NE(std::get<EdsError>(r).describe().find("/nonexistent/dir/x.eds: cannot read"),
            std::string::npos);
}

TEST(Eds, TruncatedAndBinaryInputNeverCrash) {
  // Every prefix of a valid file either parses or gives an error with a line inside the text.
  for (std::size_t n = 0; n < kMinimal.size(); n += 7) {
    const EdsResult r = parse_eds(kMinimal.substr(0, n), "p.eds", 1);
    if (const auto* e = std::get_if<EdsError>(&r)) {
      EXPECT_LE(e->line, 36);
      EXPECT_FALSE(e->message.empty());
    }
  }
  std::string bin(300, '\0');
  for (std::size_t i = 0; i < bin.size(); ++i) bin[i] = static_cast<char>(i * 37);
  EXPECT_TRUE(std::holds_alternative<EdsError>(parse_eds(bin, "b.eds", 1)));
}

}  // namespace
}  // namespace rigdrive::hal
