#include "rigdrive/hal/codec/signal_map_json.hpp"

#include <charconv>

#include "rigdrive/common/json_section.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"

namespace rigdrive::hal {

namespace {

using json = nlohmann::json;
using Section = common::JsonSection<SignalMapError>;

struct TypeName {
  DataType type;
  const char* name;
};
constexpr TypeName kTypes[] = {
    {DataType::integer8, "INTEGER8"},     {DataType::integer16, "INTEGER16"},
    {DataType::integer32, "INTEGER32"},   {DataType::unsigned8, "UNSIGNED8"},
    {DataType::unsigned16, "UNSIGNED16"}, {DataType::unsigned32, "UNSIGNED32"},
};

const char* type_name(DataType t) {
  for (const auto& n : kTypes) {
    if (n.type == t) return n.name;
  }
  return "?";
}

uint16_t object_index(const json& v, const std::string& key) {
  if (v.is_number_integer()) {
    const int64_t x = v.get<int64_t>();
    if (x < 1 || x > 0xFFFF)
      throw SignalMapError(key, "out of range: " + v.dump() + " (0x0001..0xFFFF)");
    return static_cast<uint16_t>(x);
  }
  if (!v.is_string())
    throw SignalMapError(key, "must be an object index (\"0x6004\" or an integer), got " +
                                  common::json_type_name(v));
  const std::string s = v.get<std::string>();
  unsigned long x = 0;
  const bool hex = s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X');
  const char* b = s.data() + (hex ? 2 : 0);
  const auto r = std::from_chars(b, s.data() + s.size(), x, hex ? 16 : 10);
  if (r.ec != std::errc{} || r.ptr != s.data() + s.size() || x < 1 || x > 0xFFFF)
    throw SignalMapError(key, "\"" + s + "\" is not an object index (0x0001..0xFFFF)");
  return static_cast<uint16_t>(x);
}

void apply_entry(SignalSpec& sp, Signal signal, const json& v, const std::string& path) {
  if (v.is_null()) {
    sp = SignalSpec{};
    return;
  }
  Section e(v, path);
  const bool was_mapped = sp.mapped;
  std::string node;
  if (e.string("node", node)) {
    const auto r = node_role_from_string(node);
    if (!r)
      throw SignalMapError(e.name("node"),
                           "unknown node \"" + node + "\" (drive, encoder, displacement)");
    sp.node = *r;
  }
  if (const json* o = e.find_value("object")) sp.index = object_index(*o, e.name("object"));
  e.integer("sub", sp.sub, 0, 255);
  std::string type;
  if (e.string("type", type)) {
    bool found = false;
    for (const auto& n : kTypes) {
      if (type == n.name) {
        sp.type = n.type;
        found = true;
      }
    }
    if (!found)
      throw SignalMapError(e.name("type"),
                           "\"" + type + "\" is not INTEGER8/16/32 or UNSIGNED8/16/32");
  }
  if (const json* sc = e.find_value("scale")) {
    if (!sc->is_number())
      throw SignalMapError(e.name("scale"),
                           "must be a number (SI per count), got " + common::json_type_name(*sc));
    const double x = sc->get<double>();
    if (!std::isfinite(x) || x == 0.0)
      throw SignalMapError(e.name("scale"), "must be a finite non-zero number, got " + sc->dump());
    sp.scale = x;
    sp.device_unit = DeviceUnit::none;
  }
  std::string unit;
  if (e.string("unit", unit)) {
    const auto u = device_unit_from_string(unit);
    if (!u)
      throw SignalMapError(e.name("unit"),
                           "unknown device unit \"" + unit +
                               "\" (none, cia402-torque, cia402-position, cia402-velocity, "
                               "cia406-position, cia406-speed, cia404-value)");
    sp.device_unit = *u;
  }
  e.number("offset", sp.offset, -1e12, 1e12);
  int sign = sp.sign;
  if (e.integer("sign", sign, -1, 1)) {
    if (sign == 0) throw SignalMapError(e.name("sign"), "must be 1 or -1");
    sp.sign = static_cast<int8_t>(sign);
  }
  e.integer("max_abs", sp.max_abs, 0, INT64_MAX);
  e.finish();
  sp.mapped = true;
  if (!was_mapped && sp.index == 0)
    throw SignalMapError(path, std::string(to_string(signal)) +
                                   " is not in the presets: give node, object, sub and type");
}

}  // namespace

SignalMap parse_signal_map(const json* section, const std::string& path, bool lateral) {
  SignalMap map = rigdrive_signal_map(lateral);
  if (section == nullptr) return map;
  Section s(*section, path);
  for (const NodeRole r : kNodeRoles) {
    std::string preset;
    if (!s.string(std::string(to_string(r)).c_str(), preset)) continue;
    if (auto err = apply_preset(map, r, preset)) throw SignalMapError(s.name(to_string(r)), *err);
  }
  if (const json* m = s.object("map")) {
    for (const auto& [name, v] : m->items()) {
      const auto sig = signal_from_string(name);
      const std::string key = s.name("map") + "." + name;
      if (!sig) {
        std::string names;
        for (const Signal x : kSignals)
          names += (names.empty() ? "" : ", ") + std::string(to_string(x));
        throw SignalMapError(key, "unknown signal (signals: " + names + ")");
      }
      apply_entry(map[*sig], *sig, v, key);
    }
  }
  s.finish();
  return map;
}

json signal_map_json(const SignalMap& map) {
  json j = json::object();
  for (const Signal s : kSignals) {
    const SignalSpec& sp = map[s];
    if (!sp.mapped) {
      j[std::string(to_string(s))] = nullptr;
      continue;
    }
    json e{{"node", std::string(to_string(sp.node))},
           {"object", hex_text(sp.index, 4)},
           {"sub", sp.sub},
           {"type", type_name(sp.type)},
           {"scale", sp.scale},
           {"unit", std::string(to_string(sp.device_unit))},
           {"offset", sp.offset},
           {"sign", sp.sign}};
    if (sp.max_abs != 0) e["max_abs"] = sp.max_abs;
    j[std::string(to_string(s))] = e;
  }
  return j;
}

}  // namespace rigdrive::hal
