// The parameters of the status socket's `sdo_read` / `sdo_write` requests (commissioning, see
// docs/operations.md) and the typed values they carry. Pure and shared by the daemon (which
// parses requests) and the `rigdrive` CLI (which checks its arguments before connecting):
//   {"node": "drive" | 16, "index": "0x6060" | 24672, "sub": 0, "type": "i8", "value": 10}
// Numbers may be JSON integers or text in decimal or 0x hex ("010" is decimal ten, unlike an
// EDS). No exceptions leave these functions; every problem is a message naming the parameter.
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace rigdrive::daemon {

enum class SdoValueKind : uint8_t { unsigned_int, signed_int, real, string, octets };

// How a value is written on the wire. bytes = 0: any length (strings, octets).
struct SdoValueType {
  std::string_view name;
  SdoValueKind kind = SdoValueKind::unsigned_int;
  uint8_t bytes = 0;
};

// The types `--type` / "type" may name (for objects the node's EDS does not describe).
inline constexpr std::array<SdoValueType, 14> kSdoValueTypes{{
    {"u8", SdoValueKind::unsigned_int, 1},
    {"u16", SdoValueKind::unsigned_int, 2},
    {"u24", SdoValueKind::unsigned_int, 3},
    {"u32", SdoValueKind::unsigned_int, 4},
    {"u64", SdoValueKind::unsigned_int, 8},
    {"i8", SdoValueKind::signed_int, 1},
    {"i16", SdoValueKind::signed_int, 2},
    {"i24", SdoValueKind::signed_int, 3},
    {"i32", SdoValueKind::signed_int, 4},
    {"i64", SdoValueKind::signed_int, 8},
    {"r32", SdoValueKind::real, 4},
    {"r64", SdoValueKind::real, 8},
    {"str", SdoValueKind::string, 0},  // visible string
    {"hex", SdoValueKind::octets, 0},  // raw octets as hex digits ("01 a0 ff")
}};

std::optional<SdoValueType> sdo_value_type(std::string_view name) noexcept;
std::string sdo_value_type_names();  // "u8, u16, ..., hex"

// Longest value a request may write or the daemon reads back (segmented transfers take two loop
// periods per 7 bytes, and the status socket waits for them).
inline constexpr std::size_t kSdoMaxValueBytes = 256;

struct SdoNodeRef {
  std::string role;  // a hal::NodeRole's name, or empty when the node was given as an id
  int node_id = 0;   // 1..127 when given as an id, else 0
};

struct SdoParams {
  SdoNodeRef node;
  uint16_t index = 0;
  uint8_t sub = 0;
  std::optional<SdoValueType> type;  // "type" given
  nlohmann::json value;              // sdo_write: the value as given (number or string)
};

// Decimal or 0x-hex integer text with an optional '-' (decimal only), within lo..hi.
std::optional<int64_t> parse_sdo_integer(std::string_view text, int64_t lo, int64_t hi) noexcept;

// The node argument: a role name or an id 1..127. Error names what is wrong.
std::variant<SdoNodeRef, std::string> parse_sdo_node(std::string_view text);

// A request's params, strictly: unknown keys are refused, each problem names the key
// ("sub: must be 0..255 (decimal or 0x hex), got '300'"). write: "value" required.
std::variant<SdoParams, std::string> parse_sdo_params(const nlohmann::json& params, bool write);

// The value as little-endian bytes of type t, or why not ("value 300 does not fit u8
// (0..255)"). Integer types take JSON integers or text (decimal, or 0x hex as the raw bit
// pattern, so 0xFD is -3 for i8); reals take numbers; str takes a string; hex takes hex digits.
std::variant<std::vector<uint8_t>, std::string> encode_sdo_value(const SdoValueType& t,
                                                                 const nlohmann::json& value);

// What came back, for the reply: {"value": ..., "hex": "0A", "bytes": 1}. A length that does
// not fit t gives value null and "size_error" saying so. t == nullopt: an unsigned integer
// when 1..8 bytes, else null.
nlohmann::json decode_sdo_value(const std::optional<SdoValueType>& t,
                                std::span<const uint8_t> bytes);

std::string sdo_hex_bytes(std::span<const uint8_t> bytes);  // "0A 00 FF"

}  // namespace rigdrive::daemon
