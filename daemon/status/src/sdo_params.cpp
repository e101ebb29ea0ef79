#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <rigdrive/common/json_section.hpp>
#include <rigdrive/daemon/sdo_params.hpp>
#include <rigdrive/hal/codec/rig_layout.hpp>
#include <stdexcept>

namespace rigdrive::daemon {
namespace {

using nlohmann::json;

// JsonSection reports by exception; it never leaves this file (parse_sdo_params catches it).
struct ParamError : std::runtime_error {
  ParamError(const std::string& key, const std::string& what)
      : std::runtime_error(key + ": " + what) {}
};
using Section = common::JsonSection<ParamError>;

// Unsigned magnitude of decimal or 0x-hex text (no sign). nullopt if malformed or > 2^64-1.
std::optional<uint64_t> parse_magnitude(std::string_view text, bool* hex) noexcept {
  int base = 10;
  if (text.size() > 2 && text[0] == '0' && (text[1] == 'x' || text[1] == 'X')) {
    base = 16;
    text.remove_prefix(2);
  }
  if (hex) *hex = base == 16;
  if (text.empty()) return std::nullopt;
  uint64_t v = 0;
  const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v, base);
  if (ec != std::errc() || p != text.data() + text.size()) return std::nullopt;
  return v;
}

// A parameter that may be a JSON integer or integer text, as text for one parser.
std::optional<std::string> integer_text(const json& v) {
  if (v.is_number_unsigned()) return std::to_string(v.get<uint64_t>());
  if (v.is_number_integer()) return std::to_string(v.get<int64_t>());
  if (v.is_string()) return v.get<std::string>();
  return std::nullopt;
}

int64_t read_integer(Section& s, const char* key, int64_t lo, int64_t hi, bool required) {
  const json* v = s.find_value(key);
  if (v == nullptr) {
    if (required) throw ParamError(key, "missing");
    return 0;
  }
  const auto text = integer_text(*v);
  const auto n = text ? parse_sdo_integer(*text, lo, hi) : std::nullopt;
  if (!n) {
    throw ParamError(key, "must be " + std::to_string(lo) + ".." + std::to_string(hi) +
                              " (decimal or 0x hex), got " +
                              (text ? "'" + *text + "'" : v->dump()));
  }
  return *n;
}

std::string range_text(const SdoValueType& t) {
  const unsigned bits = 8u * t.bytes;
  if (t.kind == SdoValueKind::unsigned_int) {
    return "0.." + std::to_string(bits == 64 ? std::numeric_limits<uint64_t>::max()
                                             : (uint64_t{1} << bits) - 1);
  }
  const int64_t max = bits == 64 ? std::numeric_limits<int64_t>::max()
                                 : static_cast<int64_t>((uint64_t{1} << (bits - 1)) - 1);
  return std::to_string(-max - 1) + ".." + std::to_string(max);
}

std::vector<uint8_t> le(uint64_t v, std::size_t n) {
  std::vector<uint8_t> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<uint8_t>(v >> (8 * i));
  return out;
}

// An integer value of t's width: the bit pattern, or why it does not fit.
std::variant<std::vector<uint8_t>, std::string> encode_integer(const SdoValueType& t,
                                                               const json& value) {
  const auto text = integer_text(value);
  const std::string shown = text ? *text : value.dump();
  const std::string bad = "value '" + shown + "' does not fit " + std::string(t.name) + " (" +
                          range_text(t) +
                          (t.kind == SdoValueKind::signed_int ? ", or 0x hex" : "") + ")";
  if (!text) return bad;
  const unsigned bits = 8u * t.bytes;
  const uint64_t mask = bits == 64 ? ~uint64_t{0} : (uint64_t{1} << bits) - 1;
  std::string_view s = *text;
  const bool negative = !s.empty() && s.front() == '-';
  if (negative) s.remove_prefix(1);
  bool hex = false;
  const auto mag = parse_magnitude(s, &hex);
  if (!mag || (negative && hex)) return bad;
  if (!negative) {
    if (*mag > mask) return bad;
    // Decimal into a signed type must be within its positive range; hex is the bit pattern.
    if (t.kind == SdoValueKind::signed_int && !hex && *mag > (mask >> 1)) return bad;
    return le(*mag, t.bytes);
  }
  if (t.kind != SdoValueKind::signed_int || *mag > (mask >> 1) + 1) return bad;
  return le((~*mag + 1) & mask, t.bytes);
}

std::variant<std::vector<uint8_t>, std::string> encode_real(const SdoValueType& t,
                                                            const json& value) {
  double d = 0;
  if (value.is_number()) {
    d = value.get<double>();
  } else if (value.is_string()) {
    const std::string s = value.get<std::string>();
    const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), d);
    if (s.empty() || ec != std::errc() || p != s.data() + s.size()) d = std::nan("");
  } else {
    d = std::nan("");
  }
  if (!std::isfinite(d) ||
      (t.bytes == 4 && std::abs(d) > static_cast<double>(std::numeric_limits<float>::max()))) {
    return "value " + value.dump() + " is not a finite " + std::string(t.name) + " number";
  }
  if (t.bytes == 4) return le(std::bit_cast<uint32_t>(static_cast<float>(d)), 4);
  return le(std::bit_cast<uint64_t>(d), 8);
}

std::variant<std::vector<uint8_t>, std::string> encode_octets(const json& value) {
  if (!value.is_string()) return "value must be hex digits as a string (\"01 a0 ff\")";
  std::string digits;
  for (const char ch : value.get<std::string>()) {
    if (ch == ' ' || ch == ':') continue;
    if (!std::isxdigit(static_cast<unsigned char>(ch)))
      return "value '" + value.get<std::string>() + "' is not hex digits";
    digits.push_back(ch);
  }
  if (digits.empty() || digits.size() % 2 != 0)
    return "value '" + value.get<std::string>() + "' is not a whole number of hex bytes";
  std::vector<uint8_t> out;
  for (std::size_t i = 0; i < digits.size(); i += 2) {
    uint8_t b = 0;
    std::from_chars(digits.data() + i, digits.data() + i + 2, b, 16);
    out.push_back(b);
  }
  return out;
}

uint64_t le_value(std::span<const uint8_t> b) {
  uint64_t v = 0;
  for (std::size_t i = 0; i < b.size() && i < 8; ++i) v |= uint64_t{b[i]} << (8 * i);
  return v;
}

json decode_integer(const SdoValueType& t, std::span<const uint8_t> b) {
  const uint64_t raw = le_value(b);
  if (t.kind == SdoValueKind::unsigned_int) return raw;
  const unsigned bits = 8u * t.bytes;
  if (bits == 64) return static_cast<int64_t>(raw);
  const uint64_t sign = uint64_t{1} << (bits - 1);
  return static_cast<int64_t>((raw ^ sign) - sign);  // sign-extend
}

}  // namespace

std::optional<SdoValueType> sdo_value_type(std::string_view name) noexcept {
  for (const SdoValueType& t : kSdoValueTypes) {
    if (t.name == name) return t;
  }
  return std::nullopt;
}

std::string sdo_value_type_names() {
  std::string s;
  for (const SdoValueType& t : kSdoValueTypes) s += (s.empty() ? "" : ", ") + std::string(t.name);
  return s;
}

std::optional<int64_t> parse_sdo_integer(std::string_view text, int64_t lo, int64_t hi) noexcept {
  const bool negative = !text.empty() && text.front() == '-';
  if (negative) text.remove_prefix(1);
  bool hex = false;
  const auto mag = parse_magnitude(text, &hex);
  if (!mag || (negative && hex) ||
      *mag > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
    return std::nullopt;
  const int64_t v = negative ? -static_cast<int64_t>(*mag) : static_cast<int64_t>(*mag);
  if (v < lo || v > hi) return std::nullopt;
  return v;
}

std::variant<SdoNodeRef, std::string> parse_sdo_node(std::string_view text) {
  SdoNodeRef n;
  if (hal::node_role_from_string(text)) {
    n.role = std::string(text);
    return n;
  }
  const auto id = parse_sdo_integer(text, 1, 127);
  if (!id) {
    return "node must be drive, encoder, displacement or a node id 1..127 (decimal or 0x hex), "
           "got '" +
           std::string(text) + "'";
  }
  n.node_id = static_cast<int>(*id);
  return n;
}

std::variant<SdoParams, std::string> parse_sdo_params(const json& params, bool write) {
  try {
    Section s(params, "");
    SdoParams p;
    const json* node = s.find_value("node");
    if (node == nullptr) throw ParamError("node", "missing");
    const auto node_text =
        node->is_string() ? std::optional(node->get<std::string>()) : integer_text(*node);
    if (!node_text)
      throw ParamError("node", "must be a role name or a node id, got " + node->dump());
    auto n = parse_sdo_node(*node_text);
    if (auto* e = std::get_if<std::string>(&n)) throw std::runtime_error(*e);
    p.node = std::get<SdoNodeRef>(n);
    p.index = static_cast<uint16_t>(read_integer(s, "index", 0, 0xFFFF, true));
    p.sub = static_cast<uint8_t>(read_integer(s, "sub", 0, 0xFF, true));
    std::string type;
    if (s.string("type", type)) {
      p.type = sdo_value_type(type);
      if (!p.type)
        throw ParamError("type",
                         "unknown type '" + type + "' (known: " + sdo_value_type_names() + ")");
    }
    if (write) {
      const json* v = s.find_value("value");
      if (v == nullptr) throw ParamError("value", "missing");
      if (!v->is_number() && !v->is_string())
        throw ParamError("value",
                         "must be a number or a string, got " + std::string(v->type_name()));
      p.value = *v;
    }
    s.finish();
    return p;
  } catch (const std::exception& e) {
    return std::string(e.what());
  }
}

std::variant<std::vector<uint8_t>, std::string> encode_sdo_value(const SdoValueType& t,
                                                                 const json& value) {
  std::variant<std::vector<uint8_t>, std::string> out;
  switch (t.kind) {
    case SdoValueKind::unsigned_int:
    case SdoValueKind::signed_int:
      out = encode_integer(t, value);
      break;
    case SdoValueKind::real:
      out = encode_real(t, value);
      break;
    case SdoValueKind::string: {
      if (!value.is_string()) return "value must be a string for " + std::string(t.name);
      const std::string& text = value.get_ref<const std::string&>();
      out = std::vector<uint8_t>(text.begin(), text.end());
      break;
    }
    case SdoValueKind::octets:
      out = encode_octets(value);
      break;
  }
  if (const auto* b = std::get_if<std::vector<uint8_t>>(&out)) {
    if (b->empty()) return std::string("value must not be empty");
    if (b->size() > kSdoMaxValueBytes)
      return "value is " + std::to_string(b->size()) + " bytes; at most " +
             std::to_string(kSdoMaxValueBytes) + " are written";
  }
  return out;
}

json decode_sdo_value(const std::optional<SdoValueType>& t, std::span<const uint8_t> bytes) {
  json r{{"hex", sdo_hex_bytes(bytes)}, {"bytes", bytes.size()}, {"value", nullptr}};
  if (!t) {
    if (!bytes.empty() && bytes.size() <= 8) r["value"] = le_value(bytes);
    return r;
  }
  if (t->bytes != 0 && bytes.size() != t->bytes) {
    r["size_error"] = "the node sent " + std::to_string(bytes.size()) + " bytes, " +
                      std::string(t->name) + " has " + std::to_string(t->bytes);
    return r;
  }
  switch (t->kind) {
    case SdoValueKind::unsigned_int:
    case SdoValueKind::signed_int:
      r["value"] = decode_integer(*t, bytes);
      break;
    case SdoValueKind::real:
      if (t->bytes == 4) {
        r["value"] =
            static_cast<double>(std::bit_cast<float>(static_cast<uint32_t>(le_value(bytes))));
      } else {
        r["value"] = std::bit_cast<double>(le_value(bytes));
      }
      if (!std::isfinite(r["value"].get<double>())) r["value"] = nullptr;  // JSON has no NaN
      break;
    case SdoValueKind::string: {
      std::string s(bytes.begin(), bytes.end());
      while (!s.empty() && s.back() == '\0') s.pop_back();
      r["value"] = s;
      break;
    }
    case SdoValueKind::octets:
      r["value"] = sdo_hex_bytes(bytes);
      break;
  }
  return r;
}

std::string sdo_hex_bytes(std::span<const uint8_t> bytes) {
  static constexpr char kDigits[] = "0123456789ABCDEF";
  std::string s;
  for (const uint8_t b : bytes) {
    if (!s.empty()) s.push_back(' ');
    s.push_back(kDigits[b >> 4]);
    s.push_back(kDigits[b & 0xF]);
  }
  return s;
}

}  // namespace rigdrive::daemon
