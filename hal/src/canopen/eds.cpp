#include "rigdrive/hal/canopen/eds.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

namespace rigdrive::hal {

namespace {

std::string_view trim(std::string_view s) noexcept {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}
std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}
bool iequals(std::string_view a, std::string_view b) noexcept {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}
std::optional<uint64_t> parse_hex(std::string_view s) noexcept {
  if (s.empty() || s.size() > 16) return std::nullopt;
  uint64_t v = 0;
  for (char c : s) {
    const int d = std::isdigit(static_cast<unsigned char>(c))
                      ? c - '0'
                      : (std::isxdigit(static_cast<unsigned char>(c))
                             ? std::tolower(static_cast<unsigned char>(c)) - 'a' + 10
                             : -1);
    if (d < 0) return std::nullopt;
    v = v * 16 + static_cast<uint64_t>(d);
  }
  return v;
}
std::string hex4(uint16_t index) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%04X", static_cast<unsigned>(index));
  return b;
}
std::string object_name(uint16_t index, std::optional<uint8_t> sub) {
  std::string s = hex4(index);
  if (sub) s += "sub" + std::to_string(*sub);
  return s;
}

struct Key {
  std::string value;
  int line = 0;
};
struct Section {
  std::string name;  // as written
  int line = 0;
  std::map<std::string, Key> keys;  // lower-case key
  const Key* get(std::string_view k) const {
    auto it = keys.find(lower(k));
    return it == keys.end() ? nullptr : &it->second;
  }
};

// [1018] -> {0x1018, not a sub}; [1018sub2] -> {0x1018, sub 2}; anything else -> nullopt.
struct SectionId {
  uint16_t index = 0;
  bool is_sub = false;
  uint8_t sub = 0;
};
std::optional<SectionId> object_section(std::string_view name) {
  if (name.size() < 4) return std::nullopt;
  const auto idx = parse_hex(name.substr(0, 4));
  if (!idx) return std::nullopt;
  SectionId id;
  id.index = static_cast<uint16_t>(*idx);
  if (name.size() == 4) return id;
  if (name.size() > 7 && iequals(name.substr(4, 3), "sub")) {
    const auto sub = parse_hex(name.substr(7));
    if (!sub || *sub > 0xFF) return std::nullopt;
    id.is_sub = true;
    id.sub = static_cast<uint8_t>(*sub);
    return id;
  }
  return std::nullopt;
}

class Parser {
 public:
  Parser(std::string file, uint8_t node) : file_(std::move(file)), node_(node) {}

  EdsResult run(std::string_view text) {
    if (!split(text)) return error_;
    Eds eds;
    eds.file = file_;
    eds.node_id = node_;
    if (!device_info(eds.device)) return error_;
    if (!objects(eds)) return error_;
    if (!object_lists(eds)) return error_;
    return eds;
  }

 private:
  bool fail(int line, std::string object, std::string message) {
    error_ = EdsError{file_, line, std::move(object), std::move(message)};
    return false;
  }

  bool split(std::string_view text) {
    int line = 0;
    Section* cur = nullptr;
    std::size_t pos = 0;
    while (pos <= text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      std::string_view l = trim(text.substr(pos, end - pos));
      pos = end + 1;
      ++line;
      if (l.empty() || l.front() == ';' || l.front() == '#') {
        if (end == text.size()) break;
        continue;
      }
      if (l.front() == '[') {
        if (l.back() != ']' || l.size() < 3) {
          return fail(line, {}, "section header without closing ']': \"" + std::string(l) + "\"");
        }
        const std::string name(trim(l.substr(1, l.size() - 2)));
        const std::string key = lower(name);
        if (sections_.count(key) != 0) {
          return fail(
              line, "[" + name + "]",
              "duplicate section (first at line " + std::to_string(sections_[key].line) + ")");
        }
        order_.push_back(key);
        cur = &sections_[key];
        cur->name = name;
        cur->line = line;
      } else {
        const std::size_t eq = l.find('=');
        if (eq == std::string_view::npos || eq == 0) {
          return fail(line, cur ? "[" + cur->name + "]" : std::string{},
                      "not a section, key=value or comment: \"" + std::string(l) + "\"");
        }
        if (!cur) return fail(line, {}, "key=value before the first section");
        const std::string k = lower(trim(l.substr(0, eq)));
        if (cur->keys.count(k) != 0) {
          return fail(line, "[" + cur->name + "]",
                      "duplicate key " + std::string(trim(l.substr(0, eq))));
        }
        cur->keys[k] = Key{std::string(trim(l.substr(eq + 1))), line};
      }
      if (end == text.size()) break;
    }
    return true;
  }

  const Section* section(std::string_view name) const {
    auto it = sections_.find(lower(name));
    return it == sections_.end() ? nullptr : &it->second;
  }

  bool number(const Section& s, std::string_view key, const std::string& obj, uint32_t& out,
              bool required) {
    const Key* k = s.get(key);
    if (!k) {
      if (!required) return true;
      return fail(s.line, obj, "missing " + std::string(key));
    }
    const auto v = parse_eds_integer(k->value, node_);
    if (!v || *v < 0 || *v > 0xFFFFFFFF) {
      return fail(k->line, obj,
                  std::string(key) + ": not a 32-bit unsigned number: \"" + k->value + "\"");
    }
    out = static_cast<uint32_t>(*v);
    return true;
  }

  bool device_info(DeviceInfo& d) {
    const Section* s = section("DeviceInfo");
    if (!s) return fail(0, "[DeviceInfo]", "missing section");
    const std::string obj = "[DeviceInfo]";
    if (const Key* k = s->get("VendorName")) d.vendor_name = k->value;
    if (const Key* k = s->get("ProductName")) d.product_name = k->value;
    return number(*s, "VendorNumber", obj, d.vendor_number, false) &&
           number(*s, "ProductNumber", obj, d.product_number, false) &&
           number(*s, "RevisionNumber", obj, d.revision_number, false);
  }

  bool value_bytes(DataType t, const Key& k, const std::string& obj, std::vector<uint8_t>& out) {
    const std::string_view text = k.value;
    if (t == DataType::visible_string || t == DataType::unicode_string) {
      out.assign(text.begin(), text.end());
      return true;
    }
    if (t == DataType::domain) {
      out.clear();
      return true;
    }
    if (t == DataType::octet_string) {
      std::string hex;
      for (char c : text) {
        if (!std::isspace(static_cast<unsigned char>(c))) hex += c;
      }
      if (hex.size() % 2 != 0) return fail(k.line, obj, "DefaultValue: odd number of hex digits");
      out.clear();
      for (std::size_t i = 0; i < hex.size(); i += 2) {
        const auto b = parse_hex(std::string_view(hex).substr(i, 2));
        if (!b) return fail(k.line, obj, "DefaultValue: not hex: \"" + std::string(text) + "\"");
        out.push_back(static_cast<uint8_t>(*b));
      }
      return true;
    }
    const std::size_t size = size_of(t).value_or(0);
    if (text.empty()) {
      out.assign(size, 0);
      return true;
    }
    if (t == DataType::real32 || t == DataType::real64) {
      const std::string s(text);
      char* endp = nullptr;
      errno = 0;
      const double d = std::strtod(s.c_str(), &endp);
      if (endp == s.c_str() || *endp != '\0' || errno != 0) {
        return fail(k.line, obj, "DefaultValue: not a real number: \"" + s + "\"");
      }
      uint64_t bits = 0;
      if (t == DataType::real32) {
        const auto f = static_cast<float>(d);
        uint32_t b32 = 0;
        std::memcpy(&b32, &f, 4);
        bits = b32;
      } else {
        std::memcpy(&bits, &d, 8);
      }
      out.resize(size);
      for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<uint8_t>(bits >> (8 * i));
      return true;
    }
    const auto v = parse_eds_integer(text, node_);
    if (!v) return fail(k.line, obj, "DefaultValue: not a number: \"" + std::string(text) + "\"");
    const int bits = static_cast<int>(size * 8);
    if (bits <= 0) return fail(k.line, obj, "DefaultValue: the data type has no size");
    // Signed types take a negative value or its two's complement bit pattern. 64 bits: the
    // lower bound is INT64_MIN itself (negating 2^63 overflowed: found by fuzz_eds).
    const int64_t lo = !is_signed(t) ? 0
                       : bits >= 64  ? std::numeric_limits<int64_t>::min()
                                     : -(int64_t{1} << (bits - 1));
    const int64_t hi = bits >= 63 ? std::numeric_limits<int64_t>::max() : (int64_t{1} << bits) - 1;
    if (t == DataType::boolean ? (*v != 0 && *v != 1) : (bits < 64 && (*v < lo || *v > hi))) {
      return fail(
          k.line, obj,
          "DefaultValue: " + std::string(text) + " out of range of " + std::string(to_string(t)));
    }
    out.resize(size);
    const auto u = static_cast<uint64_t>(*v);
    for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<uint8_t>(u >> (8 * i));
    return true;
  }

  bool entry(const Section& s, uint16_t index, uint8_t sub, std::optional<uint8_t> sub_of_name,
             Eds& eds) {
    const std::string obj = object_name(index, sub_of_name);
    EdsEntry e;
    e.index = index;
    e.sub = sub;
    e.line = s.line;
    if (const Key* k = s.get("ParameterName")) e.name = k->value;
    uint32_t dt = 0;
    if (!number(s, "DataType", obj, dt, true)) return false;
    const auto type = data_type_from_code(dt);
    if (!type) {
      return fail(s.get("DataType")->line, obj,
                  "DataType: unsupported data type " + s.get("DataType")->value);
    }
    e.data_type = *type;
    const Key* acc = s.get("AccessType");
    if (!acc) return fail(s.line, obj, "missing AccessType");
    const auto a = access_from_text(acc->value);
    if (!a) return fail(acc->line, obj, "AccessType: not ro/wo/rw/rwr/rww/const: " + acc->value);
    e.access = *a;
    if (const Key* k = s.get("PDOMapping")) {
      const auto v = parse_eds_integer(k->value, node_);
      if (!v || (*v != 0 && *v != 1)) return fail(k->line, obj, "PDOMapping: not 0 or 1");
      e.pdo_mapping = *v == 1;
    }
    for (const char* lim : {"LowLimit", "HighLimit"}) {
      if (const Key* k = s.get(lim); k && !k->value.empty()) {
        const auto v = parse_eds_integer(k->value, node_);
        if (!v) return fail(k->line, obj, std::string(lim) + ": not a number: " + k->value);
        (std::strcmp(lim, "LowLimit") == 0 ? e.low_limit : e.high_limit) = *v;
      }
    }
    const Key* val = s.get("ParameterValue");  // DCF: the configured value wins
    if (!val) val = s.get("DefaultValue");
    if (val) {
      if (!value_bytes(e.data_type, *val, obj, e.value)) return false;
    } else {
      e.value.assign(size_of(e.data_type).value_or(0), 0);
    }
    if (e.low_limit && e.high_limit && *e.low_limit > *e.high_limit) {
      return fail(s.line, obj, "LowLimit above HighLimit");
    }
    eds.entries[{index, sub}] = std::move(e);
    return true;
  }

  bool objects(Eds& eds) {
    // Objects first, then their sub-objects.
    for (const std::string& key : order_) {
      const Section& s = sections_.at(key);
      const auto os = object_section(s.name);
      if (!os || os->is_sub) continue;
      const uint16_t index = os->index;
      const std::string obj = object_name(index, std::nullopt);
      EdsObject o;
      o.index = index;
      o.line = s.line;
      const Key* pn = s.get("ParameterName");
      if (!pn) return fail(s.line, obj, "missing ParameterName");
      o.name = pn->value;
      uint32_t ot = 0x7;
      if (!number(s, "ObjectType", obj, ot, false)) return false;
      switch (ot) {
        case 0x0:
        case 0x5:
        case 0x6:
          continue;  // NULL, DEFTYPE, DEFSTRUCT: no value of their own
        case 0x2:
          o.type = ObjectType::domain;
          break;
        case 0x7:
          o.type = ObjectType::var;
          break;
        case 0x8:
          o.type = ObjectType::array;
          break;
        case 0x9:
          o.type = ObjectType::record;
          break;
        default:
          return fail(s.get("ObjectType")->line, obj,
                      "ObjectType: not 0x2/0x7/0x8/0x9: " + s.get("ObjectType")->value);
      }
      if (o.type == ObjectType::var || o.type == ObjectType::domain) {
        if (!entry(s, index, 0, std::nullopt, eds)) return false;
      } else {
        if (const Key* c = s.get("CompactSubObj"); c && c->value != "0") {
          return fail(c->line, obj, "CompactSubObj is not supported; list every sub-object");
        }
        uint32_t n = 0;
        if (!number(s, "SubNumber", obj, n, true)) return false;
        if (n == 0 || n > 255) return fail(s.get("SubNumber")->line, obj, "SubNumber not 1..255");
        o.sub_number = static_cast<uint8_t>(n);
      }
      eds.objects[index] = std::move(o);
    }
    for (const std::string& key : order_) {
      const Section& s = sections_.at(key);
      const auto os = object_section(s.name);
      if (!os || !os->is_sub) continue;
      const uint16_t index = os->index;
      const uint8_t sub = os->sub;
      auto it = eds.objects.find(index);
      if (it == eds.objects.end()) {
        return fail(s.line, object_name(index, sub), "sub-object without an object section");
      }
      if (it->second.type != ObjectType::array && it->second.type != ObjectType::record) {
        return fail(s.line, object_name(index, sub), "sub-object of a VAR");
      }
      if (!entry(s, index, sub, sub, eds)) return false;
    }
    for (const auto& [index, o] : eds.objects) {
      if (o.type != ObjectType::array && o.type != ObjectType::record) continue;
      int present = 0;
      for (auto it = eds.entries.lower_bound({index, 0});
           it != eds.entries.end() && it->first.first == index; ++it) {
        ++present;
      }
      if (present != o.sub_number) {
        return fail(o.line, object_name(index, std::nullopt),
                    "SubNumber " + std::to_string(o.sub_number) + " but " +
                        std::to_string(present) + " sub-object sections");
      }
      if (!eds.entry(index, 0)) return fail(o.line, object_name(index, 0), "missing sub-index 0");
    }
    return true;
  }

  bool object_lists(const Eds& eds) {
    for (const char* list : {"MandatoryObjects", "OptionalObjects", "ManufacturerObjects"}) {
      const Section* s = section(list);
      const std::string obj = std::string("[") + list + "]";
      if (!s) {
        if (std::strcmp(list, "MandatoryObjects") == 0) return fail(0, obj, "missing section");
        continue;
      }
      uint32_t n = 0;
      if (!number(*s, "SupportedObjects", obj, n, true)) return false;
      for (uint32_t i = 1; i <= n; ++i) {
        const Key* k = s->get(std::to_string(i));
        if (!k) return fail(s->line, obj, "missing entry " + std::to_string(i));
        const auto v = parse_eds_integer(k->value, node_);
        if (!v || *v < 0 || *v > 0xFFFF) return fail(k->line, obj, "not an index: " + k->value);
        if (eds.objects.count(static_cast<uint16_t>(*v)) == 0) {
          return fail(k->line, object_name(static_cast<uint16_t>(*v), std::nullopt),
                      std::string("listed in [") + list + "] but has no section");
        }
      }
    }
    if (!eds.object(0x1000)) return fail(0, "0x1000", "mandatory object missing (device type)");
    if (!eds.object(0x1001)) return fail(0, "0x1001", "mandatory object missing (error register)");
    if (!eds.object(0x1018)) return fail(0, "0x1018", "mandatory object missing (identity)");
    return true;
  }

  std::string file_;
  uint8_t node_;
  std::map<std::string, Section> sections_;
  std::vector<std::string> order_;
  EdsError error_;
};

}  // namespace

std::optional<DataType> data_type_from_code(uint32_t code) noexcept {
  switch (code) {
    case 0x01:
    case 0x02:
    case 0x03:
    case 0x04:
    case 0x05:
    case 0x06:
    case 0x07:
    case 0x08:
    case 0x09:
    case 0x0A:
    case 0x0B:
    case 0x0C:
    case 0x0D:
    case 0x0F:
    case 0x10:
    case 0x11:
    case 0x12:
    case 0x13:
    case 0x14:
    case 0x15:
    case 0x16:
    case 0x18:
    case 0x19:
    case 0x1A:
    case 0x1B:
      return static_cast<DataType>(code);
    default:
      return std::nullopt;
  }
}

std::string_view to_string(DataType t) noexcept {
  switch (t) {
    case DataType::boolean:
      return "BOOLEAN";
    case DataType::integer8:
      return "INTEGER8";
    case DataType::integer16:
      return "INTEGER16";
    case DataType::integer32:
      return "INTEGER32";
    case DataType::unsigned8:
      return "UNSIGNED8";
    case DataType::unsigned16:
      return "UNSIGNED16";
    case DataType::unsigned32:
      return "UNSIGNED32";
    case DataType::real32:
      return "REAL32";
    case DataType::visible_string:
      return "VISIBLE_STRING";
    case DataType::octet_string:
      return "OCTET_STRING";
    case DataType::unicode_string:
      return "UNICODE_STRING";
    case DataType::time_of_day:
      return "TIME_OF_DAY";
    case DataType::time_difference:
      return "TIME_DIFFERENCE";
    case DataType::domain:
      return "DOMAIN";
    case DataType::integer24:
      return "INTEGER24";
    case DataType::real64:
      return "REAL64";
    case DataType::integer40:
      return "INTEGER40";
    case DataType::integer48:
      return "INTEGER48";
    case DataType::integer56:
      return "INTEGER56";
    case DataType::integer64:
      return "INTEGER64";
    case DataType::unsigned24:
      return "UNSIGNED24";
    case DataType::unsigned40:
      return "UNSIGNED40";
    case DataType::unsigned48:
      return "UNSIGNED48";
    case DataType::unsigned56:
      return "UNSIGNED56";
    case DataType::unsigned64:
      return "UNSIGNED64";
  }
  return "unknown";
}

std::optional<std::size_t> size_of(DataType t) noexcept {
  switch (t) {
    case DataType::boolean:
    case DataType::integer8:
    case DataType::unsigned8:
      return 1;
    case DataType::integer16:
    case DataType::unsigned16:
      return 2;
    case DataType::integer24:
    case DataType::unsigned24:
      return 3;
    case DataType::integer32:
    case DataType::unsigned32:
    case DataType::real32:
      return 4;
    case DataType::integer40:
    case DataType::unsigned40:
      return 5;
    case DataType::integer48:
    case DataType::unsigned48:
    case DataType::time_of_day:
    case DataType::time_difference:
      return 6;
    case DataType::integer56:
    case DataType::unsigned56:
      return 7;
    case DataType::integer64:
    case DataType::unsigned64:
    case DataType::real64:
      return 8;
    case DataType::visible_string:
    case DataType::octet_string:
    case DataType::unicode_string:
    case DataType::domain:
      return std::nullopt;
  }
  return std::nullopt;
}

bool is_signed(DataType t) noexcept {
  switch (t) {
    case DataType::integer8:
    case DataType::integer16:
    case DataType::integer24:
    case DataType::integer32:
    case DataType::integer40:
    case DataType::integer48:
    case DataType::integer56:
    case DataType::integer64:
      return true;
    default:
      return false;
  }
}

std::optional<Access> access_from_text(std::string_view text) noexcept {
  text = trim(text);
  if (iequals(text, "ro")) return Access::ro;
  if (iequals(text, "wo")) return Access::wo;
  if (iequals(text, "rw")) return Access::rw;
  if (iequals(text, "rwr")) return Access::rwr;
  if (iequals(text, "rww")) return Access::rww;
  if (iequals(text, "const")) return Access::const_;
  return std::nullopt;
}

std::string_view to_string(Access a) noexcept {
  switch (a) {
    case Access::ro:
      return "ro";
    case Access::wo:
      return "wo";
    case Access::rw:
      return "rw";
    case Access::rwr:
      return "rwr";
    case Access::rww:
      return "rww";
    case Access::const_:
      return "const";
  }
  return "unknown";
}

std::optional<int64_t> parse_eds_integer(std::string_view text, uint8_t node_id) noexcept {
  text = trim(text);
  if (text.empty()) return std::nullopt;
  int64_t sum = 0;
  bool any = false;
  while (true) {
    const std::size_t plus = text.find('+', 1);
    std::string_view term = trim(text.substr(0, plus));
    if (term.empty()) return std::nullopt;
    if (iequals(term, "$NODEID")) {
      if (__builtin_add_overflow(sum, int64_t{node_id}, &sum)) return std::nullopt;
    } else {
      bool neg = false;
      if (term.front() == '-' || term.front() == '+') {
        neg = term.front() == '-';
        term.remove_prefix(1);
      }
      if (term.empty()) return std::nullopt;
      uint64_t v = 0;
      if (term.size() > 2 && term[0] == '0' && (term[1] == 'x' || term[1] == 'X')) {
        const auto h = parse_hex(term.substr(2));
        if (!h) return std::nullopt;
        v = *h;
      } else {
        const bool octal = term.size() > 1 && term[0] == '0';
        const uint64_t base = octal ? 8 : 10;
        if (term.size() > 20) return std::nullopt;
        for (char c : term) {
          if (c < '0' || c > (octal ? '7' : '9')) return std::nullopt;
          const uint64_t next = v * base + static_cast<uint64_t>(c - '0');
          if (next < v) return std::nullopt;
          v = next;
        }
      }
      if (neg && !any && v == uint64_t{1} << 63) {
        sum = std::numeric_limits<int64_t>::min();  // the lowest INTEGER64, -2^63
      } else if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        // UNSIGNED64 values above INT64_MAX: keep the bit pattern.
        if (neg || any) return std::nullopt;
        sum = static_cast<int64_t>(v);
      } else {
        // A sum beyond int64 is not a number of any CANopen type (and was signed overflow).
        const int64_t t = neg ? -static_cast<int64_t>(v) : static_cast<int64_t>(v);
        if (__builtin_add_overflow(sum, t, &sum)) return std::nullopt;
      }
    }
    any = true;
    if (plus == std::string_view::npos) break;
    text = text.substr(plus + 1);
  }
  return sum;
}

const EdsObject* Eds::object(uint16_t index) const {
  auto it = objects.find(index);
  return it == objects.end() ? nullptr : &it->second;
}

const EdsEntry* Eds::entry(uint16_t index, uint8_t sub) const {
  auto it = entries.find({index, sub});
  return it == entries.end() ? nullptr : &it->second;
}

std::optional<uint64_t> Eds::unsigned_value(uint16_t index, uint8_t sub) const {
  const EdsEntry* e = entry(index, sub);
  if (!e || !size_of(e->data_type) || e->value.size() > 8) return std::nullopt;
  uint64_t v = 0;
  for (std::size_t i = 0; i < e->value.size(); ++i) {
    v |= static_cast<uint64_t>(e->value[i]) << (8 * i);
  }
  return v;
}

std::string EdsError::describe() const {
  std::string s = file;
  if (line > 0) s += ":" + std::to_string(line);
  s += ": ";
  if (!object.empty()) s += (object.front() == '[' ? "" : "object ") + object + ": ";
  return s + message;
}

EdsResult parse_eds(std::string_view text, std::string file, uint8_t node_id) {
  return Parser(std::move(file), node_id).run(text);
}

EdsResult load_eds(const std::string& path, uint8_t node_id) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return EdsError{path, 0, {}, std::string("cannot read: ") + std::strerror(errno)};
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  if (text.size() > 4 * 1024 * 1024) return EdsError{path, 0, {}, "larger than 4 MiB"};
  return parse_eds(text, path, node_id);
}

}  // namespace rigdrive::hal
