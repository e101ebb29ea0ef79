// EDS / DCF reader (CiA 306, the INI format of electronic data sheets): [DeviceInfo], the object
// lists ([MandatoryObjects], [OptionalObjects], [ManufacturerObjects]), one section per object
// ([1018]) and per sub-object ([1018sub2]) with ObjectType, DataType, AccessType, DefaultValue,
// PDOMapping, SubNumber, LowLimit/HighLimit; a DCF's ParameterValue overrides the default.
// $NODEID in a value ("$NODEID+0x180", "0x200+$NODEID") is expanded with the node id given to
// the parser. Bad input is reported as an EdsError naming the file, the line and the object; the
// parser never throws on bad text and never crashes. Non-RT (allocates).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace rigdrive::hal {

// CiA 301 table 42 (object code).
enum class ObjectType : uint8_t {
  null = 0x0,
  domain = 0x2,
  deftype = 0x5,
  defstruct = 0x6,
  var = 0x7,
  array = 0x8,
  record = 0x9,
};
// CiA 301 table 44 (static data types), the ones a device may use in its dictionary.
enum class DataType : uint16_t {
  boolean = 0x0001,
  integer8 = 0x0002,
  integer16 = 0x0003,
  integer32 = 0x0004,
  unsigned8 = 0x0005,
  unsigned16 = 0x0006,
  unsigned32 = 0x0007,
  real32 = 0x0008,
  visible_string = 0x0009,
  octet_string = 0x000A,
  unicode_string = 0x000B,
  time_of_day = 0x000C,
  time_difference = 0x000D,
  domain = 0x000F,
  integer24 = 0x0010,
  real64 = 0x0011,
  integer40 = 0x0012,
  integer48 = 0x0013,
  integer56 = 0x0014,
  integer64 = 0x0015,
  unsigned24 = 0x0016,
  unsigned40 = 0x0018,
  unsigned48 = 0x0019,
  unsigned56 = 0x001A,
  unsigned64 = 0x001B,
};
std::optional<DataType> data_type_from_code(uint32_t code) noexcept;
std::string_view to_string(DataType t) noexcept;
// Size in bytes of a fixed-size type; nullopt for strings and domains.
std::optional<std::size_t> size_of(DataType t) noexcept;
bool is_signed(DataType t) noexcept;

enum class Access : uint8_t { ro, wo, rw, rwr, rww, const_ };
std::optional<Access> access_from_text(std::string_view text) noexcept;  // case-insensitive
std::string_view to_string(Access a) noexcept;
constexpr bool readable(Access a) noexcept {
  return a != Access::wo;
}
constexpr bool writable(Access a) noexcept {
  return a == Access::wo || a == Access::rw || a == Access::rwr || a == Access::rww;
}

// One sub-object (a VAR is its own sub 0).
struct EdsEntry {
  uint16_t index = 0;
  uint8_t sub = 0;
  std::string name;
  DataType data_type = DataType::unsigned8;
  Access access = Access::ro;
  bool pdo_mapping = false;
  std::vector<uint8_t> value;  // default (or DCF ParameterValue), little-endian, $NODEID expanded
  std::optional<int64_t> low_limit;
  std::optional<int64_t> high_limit;
  int line = 0;  // the line of its section header
};

struct EdsObject {
  uint16_t index = 0;
  std::string name;
  ObjectType type = ObjectType::var;
  uint8_t sub_number = 0;  // ARRAY/RECORD: SubNumber (sub-objects present)
  int line = 0;
};

struct DeviceInfo {
  std::string vendor_name;
  uint32_t vendor_number = 0;
  std::string product_name;
  uint32_t product_number = 0;
  uint32_t revision_number = 0;
};

struct Eds {
  std::string file;
  uint8_t node_id = 0;
  DeviceInfo device;
  std::map<uint16_t, EdsObject> objects;
  std::map<std::pair<uint16_t, uint8_t>, EdsEntry> entries;

  const EdsObject* object(uint16_t index) const;
  const EdsEntry* entry(uint16_t index, uint8_t sub) const;
  // The default as an unsigned/signed integer (nullopt: no such entry or not an integer type).
  std::optional<uint64_t> unsigned_value(uint16_t index, uint8_t sub) const;
};

struct EdsError {
  std::string file;
  int line = 0;        // 0 when the error is about the file as a whole
  std::string object;  // "0x1018sub2", "[DeviceInfo]", or empty
  std::string message;
  // "drive.eds:42: object 0x6060: DataType: not a number: \"abc\"".
  std::string describe() const;
};

using EdsResult = std::variant<Eds, EdsError>;

// Parses EDS/DCF text. file is only used in messages.
EdsResult parse_eds(std::string_view text, std::string file, uint8_t node_id);
// Reads and parses a file (a missing or unreadable file is an EdsError with line 0).
EdsResult load_eds(const std::string& path, uint8_t node_id);

// An integer as CiA 306 writes it: decimal, 0x hex or leading-0 octal, with an optional
// $NODEID term added ("$NODEID+0x180", "0x180+$NODEID", "$NODEID"). nullopt if malformed.
std::optional<int64_t> parse_eds_integer(std::string_view text, uint8_t node_id) noexcept;

}  // namespace rigdrive::hal
