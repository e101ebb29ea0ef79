#include "rigdrive/hal/master/node_boot.hpp"

#include <algorithm>
#include <cstdio>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/codec/protocol.hpp"

namespace rigdrive::hal {

namespace {

std::vector<PdoLayout> layouts(NodeRole role, const std::optional<std::vector<PdoLayout>>& pdos) {
  if (pdos) return *pdos;
  std::vector<PdoLayout> out;
  for (const PdoLayout& p : kRigPdos) {
    if (p.role == role) out.push_back(p);
  }
  return out;
}

class Boot {
 public:
  Boot(CanBus& bus, const NodeBootConfig& c, const BootHooks& h)
      : bus_(bus), c_(c), h_(h), sdo_(bus, c.node_id, c.sdo) {
    sdo_.pump = h.pump;
    sdo_.now = h.now;
    sdo_.other = [this](const CanFrame& f) { on_other(f); };
  }

  BootResult run() {
    if (!wait_boot_up()) return r_;
    uint64_t v = 0;
    if (!read(0x1000, 0, "device type", v) || !expect(0x1000, 0, "device type", c_.device_type, v))
      return r_;
    if (!read(0x1018, 1, "vendor-ID", v) || !expect(0x1018, 1, "vendor-ID", c_.vendor_id, v) ||
        !read(0x1018, 2, "product code", v) ||
        !expect(0x1018, 2, "product code", c_.product_code, v) || !read(0x1018, 3, "revision", v) ||
        !expect(0x1018, 3, "revision", c_.revision, v)) {
      return r_;
    }
    if (!write(0x1017, 0, "heartbeat producer", c_.heartbeat_producer_ms, 2)) return r_;
    if (c_.heartbeat_consumer_ms > 0 &&
        !write(0x1016, 1, "heartbeat consumer",
               static_cast<uint32_t>(c_.master_id) << 16 | c_.heartbeat_consumer_ms, 4)) {
      return r_;
    }
    const std::vector<PdoLayout> used = layouts(c_.role, c_.pdos);
    for (const PdoLayout& p : used) {
      if (!remap(p)) return r_;
    }
    for (const bool transmit : {true, false}) {
      for (uint8_t n = 1; n <= (transmit ? c_.tpdos : c_.rpdos); ++n) {
        const bool in_use = std::any_of(used.begin(), used.end(), [&](const PdoLayout& p) {
          return p.transmit == transmit && p.number == n;
        });
        if (!in_use && !disable(transmit, n)) return r_;
      }
    }
    for (const NodeBootConfig::Write& w : c_.writes) {
      if (!write(w.index, w.sub, "configured value", w.value, w.size)) return r_;
    }
    for (const auto& [signal, spec] : c_.device_units) {
      if (!read_unit(signal, spec)) return r_;
    }
    if (c_.role == NodeRole::drive && !drive()) return r_;
    // Every check before the start: a node whose boot fails stays pre-operational.
    if (h_.accept) {
      if (auto refused = h_.accept(r_)) return fail(0, 0, 0, *refused);
    }
    if (bus_.send(encode(NmtMessage{NmtCommand::start, c_.node_id})) != SendResult::ok) {
      return fail(0, 0, 0, "NMT start not sent (bus queue full or error)");
    }
    r_.ok = true;
    r_.message = prefix() + "booted";
    if (r_.pdos_disabled > 0)
      r_.message += " (" + std::to_string(r_.pdos_disabled) + " PDO" +
                    (r_.pdos_disabled == 1 ? "" : "s") + " the map does not use switched off)";
    return r_;
  }

 private:
  std::string prefix() const {
    return std::string(to_string(c_.role)) + " (node " + hex_text(c_.node_id, 2) + "): ";
  }
  BootResult& fail(uint16_t index, uint8_t sub, uint32_t code, const std::string& what) {
    r_.ok = false;
    r_.index = index;
    r_.sub = sub;
    r_.abort_code = code;
    r_.message = prefix() + what;
    return r_;
  }
  int64_t now() const { return h_.now ? h_.now() : monotonic_now_ns(); }
  void on_other(const CanFrame& f) {
    if (f.id == cob_heartbeat(c_.node_id) && f.dlc >= 1) {
      seen_heartbeat_ = true;
      if (f.data[0] == 0) seen_boot_up_ = true;
    }
    if (h_.other) h_.other(f);
  }

  bool wait_boot_up() {
    if (c_.reset_communication && bus_.send(encode(NmtMessage{NmtCommand::reset_communication,
                                                              c_.node_id})) != SendResult::ok) {
      fail(0, 0, 0, "NMT reset communication not sent (bus queue full or error)");
      return false;
    }
    const int64_t deadline = now() + c_.boot_up_timeout_ns;
    while (true) {
      if (seen_boot_up_ || (!c_.reset_communication && seen_heartbeat_)) return true;
      if (h_.pump) h_.pump(now());
      CanFrame f;
      const ReceiveResult res = bus_.receive(f, deadline);
      if (res == ReceiveResult::frame) {
        on_other(f);
      } else if (now() >= deadline) {
        fail(0, 0, 0,
             std::string(c_.reset_communication ? "no boot-up after NMT reset communication"
                                                : "no boot-up or heartbeat") +
                 " within " + std::to_string(c_.boot_up_timeout_ns / 1'000'000) + " ms");
        return false;
      }
    }
  }

  bool check(const SdoResult& res, uint16_t index, uint8_t sub, const char* verb,
             const std::string& what) {
    ++r_.sdo_transfers;
    r_.sdo_retries += res.retries;
    if (res.ok()) return true;
    fail(index, sub, res.abort_code,
         std::string(verb) + " " + object_text(index, sub) + " (" + what + "): " + res.describe());
    return false;
  }
  bool read(uint16_t index, uint8_t sub, const std::string& what, uint64_t& out) {
    const SdoResult res = sdo_.upload(index, sub);
    if (!check(res, index, sub, "read", what)) return false;
    const auto v = le_value(res.data);
    if (!v || res.data.empty()) {
      fail(index, sub, 0,
           "read " + object_text(index, sub) + " (" + what +
               "): " + std::to_string(res.data.size()) + " bytes, not an integer");
      return false;
    }
    out = *v;
    return true;
  }
  bool expect(uint16_t index, uint8_t sub, const std::string& what,
              const std::optional<uint32_t>& want, uint64_t got) {
    if (!want || *want == got) return true;
    fail(index, sub, 0,
         object_text(index, sub) + " (" + what + "): expected " + hex_text(*want, 8) +
             ", device has " + hex_text(got, 8));
    return false;
  }
  bool write(uint16_t index, uint8_t sub, const std::string& what, uint64_t value,
             std::size_t size) {
    return check(sdo_.download(index, sub, le_bytes(value, size)), index, sub, "write", what);
  }

  bool remap(const PdoLayout& p) {
    const uint32_t cob = p.cob_base + c_.node_id;
    const std::string name = std::string(p.transmit ? "TPDO" : "RPDO") + std::to_string(p.number);
    const uint16_t ci = p.comm_index();
    const uint16_t mi = p.mapping_index();
    if (!write(ci, 1, name + " COB-ID, disable", cob | 0x80000000u, 4)) return false;
    if (!write(mi, 0, name + " mapping count 0", 0, 1)) return false;
    for (uint8_t i = 0; i < p.count; ++i) {
      const auto sub = static_cast<uint8_t>(i + 1);
      if (!write(mi, sub, name + " mapping entry", p.entries[i].mapping_value(), 4)) return false;
    }
    if (!write(mi, 0, name + " mapping count", p.count, 1)) return false;
    if (!write(ci, 2, name + " transmission type", p.transmission_type, 1)) return false;
    return write(ci, 1, name + " COB-ID, enable", cob, 4);
  }

  // The scale a device defines for one signal, read by SDO (device_scale names what is wrong).
  bool read_unit(Signal signal, const SignalSpec& spec) {
    std::optional<std::string> failed;
    const ReadObject sdo_read = [&](uint16_t index, uint8_t sub) -> std::optional<uint64_t> {
      uint64_t v = 0;
      if (!read(index, sub, std::string(to_string(signal)) + "'s unit", v)) {
        failed = r_.message;
        return std::nullopt;
      }
      return v;
    };
    const auto scale = device_scale(spec, sdo_read);
    if (failed) return false;  // the SDO failure is the boot's message already
    if (const auto* e = std::get_if<std::string>(&scale)) {
      const UnitObjects objs = unit_objects(spec);
      fail(objs.objects[0].index, objs.objects[0].sub, 0,
           std::string(to_string(signal)) + ": " + *e);
      return false;
    }
    r_.device_scale[index(signal)] = std::get<double>(scale);
    return true;
  }

  // A PDO the map does not use: off (COB-ID bit 31), if it is on.
  bool disable(bool transmit, uint8_t number) {
    const auto comm = static_cast<uint16_t>((transmit ? 0x1800 : 0x1400) + number - 1);
    const std::string name =
        std::string(transmit ? "TPDO" : "RPDO") + std::to_string(number) + " (not in the map)";
    uint64_t cob = 0;
    if (!read(comm, 1, name + " COB-ID", cob)) return false;
    if ((cob & 0x80000000u) != 0) return true;
    if (!write(comm, 1, name + " COB-ID, disable", (cob & 0xFFFFFFFFu) | 0x80000000u, 4))
      return false;
    ++r_.pdos_disabled;
    return true;
  }

  bool drive() {
    uint64_t modes = 0;
    if (!read(obj::kSupportedDriveModes, 0, "supported drive modes", modes)) return false;
    if ((modes & obj::kSupportsCst) == 0) {
      fail(obj::kSupportedDriveModes, 0, 0,
           "0x6502sub0 (supported drive modes) " + hex_text(modes, 8) +
               ": cyclic synchronous torque (bit 9) not supported");
      return false;
    }
    if (!write(obj::kModesOfOperation, 0, "modes of operation = 10 (CST)", obj::kModeCst, 1)) {
      return false;
    }
    const auto ip = interpolation_period(c_.loop_period_ns);
    if (!ip) {
      fail(obj::kInterpolationPeriod, 1, 0,
           "loop period " + std::to_string(c_.loop_period_ns) +
               " ns cannot be written as 0x60C2 (value 1..255 x 10^index s)");
      return false;
    }
    if (!write(obj::kInterpolationPeriod, 1, "interpolation period value", ip->value, 1) ||
        !write(obj::kInterpolationPeriod, 2, "interpolation period index",
               static_cast<uint8_t>(ip->index), 1)) {
      return false;
    }
    uint64_t rated = 0, max = 0;
    if (!read(obj::kRatedTorque, 0, "motor rated torque", rated) ||
        !read(obj::kMaxTorque, 0, "max torque", max)) {
      return false;
    }
    if (rated == 0 || rated > 0xFFFFFFFFu) {
      fail(obj::kRatedTorque, 0, 0, "0x6076sub0 (motor rated torque) is 0");
      return false;
    }
    r_.rated_torque_mnm = static_cast<uint32_t>(rated);
    r_.max_torque_permille = static_cast<uint16_t>(max);
    return true;
  }

  CanBus& bus_;
  const NodeBootConfig& c_;
  const BootHooks& h_;
  SdoChannel sdo_;
  BootResult r_;
  bool seen_boot_up_ = false;
  bool seen_heartbeat_ = false;
};

}  // namespace

std::optional<InterpolationPeriod> interpolation_period(int64_t period_ns) noexcept {
  if (period_ns <= 0) return std::nullopt;
  // index 0 (s) down to -9 (ns): the first exact representation with value <= 255.
  int64_t unit = 1'000'000'000;
  for (int8_t index = 0; index >= -9; --index, unit /= 10) {
    if (period_ns % unit == 0 && period_ns / unit <= 255) {
      return InterpolationPeriod{static_cast<uint8_t>(period_ns / unit), index};
    }
  }
  return std::nullopt;
}

BootResult boot_node(CanBus& bus, const NodeBootConfig& config, const BootHooks& hooks) {
  return Boot(bus, config, hooks).run();
}

std::vector<PdoLayout> pdos_of(const PdoPlan& plan, NodeRole role) {
  std::vector<PdoLayout> out;
  for (const PdoLayout& p : plan) {
    if (p.role == role) out.push_back(p);
  }
  return out;
}

std::vector<std::pair<Signal, SignalSpec>> device_units_of(const SignalMap& map, NodeRole role) {
  std::vector<std::pair<Signal, SignalSpec>> out;
  for (const Signal s : kSignals) {
    const SignalSpec& sp = map[s];
    if (sp.mapped && sp.node == role && sp.device_unit != DeviceUnit::none &&
        sp.device_unit != DeviceUnit::cia402_torque) {
      out.emplace_back(s, sp);
    }
  }
  return out;
}

std::optional<EdsError> check_eds_for_role(
    const Eds& eds, NodeRole role, const std::optional<std::vector<PdoLayout>>& pdos,
    const std::vector<std::pair<Signal, SignalSpec>>& device_units) {
  enum class Need : uint8_t { read, write, map_tx, map_rx };
  auto check = [&](uint16_t index, uint8_t sub, std::optional<DataType> type, Need need,
                   const char* why) -> std::optional<EdsError> {
    const std::string name = object_text(index, sub);
    const EdsEntry* e = eds.entry(index, sub);
    if (!e) {
      const EdsObject* o = eds.object(index);
      return EdsError{eds.file, o ? o->line : 0, name, std::string("missing; needed for ") + why};
    }
    auto bad = [&](const std::string& m) { return EdsError{eds.file, e->line, name, m}; };
    if (type && e->data_type != *type) {
      return bad("DataType " + std::string(to_string(e->data_type)) + ", needed " +
                 std::string(to_string(*type)) + " for " + why);
    }
    if ((need == Need::read || need == Need::map_tx) && !readable(e->access)) {
      return bad(std::string("not readable (AccessType ") + std::string(to_string(e->access)) +
                 "); needed for " + why);
    }
    if ((need == Need::write || need == Need::map_rx) && !writable(e->access)) {
      return bad(std::string("not writable (AccessType ") + std::string(to_string(e->access)) +
                 "); needed for " + why);
    }
    if ((need == Need::map_tx || need == Need::map_rx) && !e->pdo_mapping) {
      return bad(std::string("PDOMapping=0; needed mapped for ") + why);
    }
    return std::nullopt;
  };
  using DT = DataType;
  struct Req {
    uint16_t index;
    uint8_t sub;
    std::optional<DT> type;
    Need need;
    const char* why;
  };
  std::vector<Req> reqs = {
      {0x1000, 0, DT::unsigned32, Need::read, "the device type check"},
      {0x1018, 1, DT::unsigned32, Need::read, "the identity check (vendor-ID)"},
      {0x1018, 2, DT::unsigned32, Need::read, "the identity check (product code)"},
      {0x1018, 3, DT::unsigned32, Need::read, "the identity check (revision)"},
      {0x1017, 0, DT::unsigned16, Need::write, "the heartbeat producer"},
  };
  if (role == NodeRole::drive) {
    reqs.push_back({obj::kSupportedDriveModes, 0, DT::unsigned32, Need::read, "the CST check"});
    reqs.push_back(
        {obj::kModesOfOperation, 0, DT::integer8, Need::write, "CST mode (0x6060 = 10)"});
    reqs.push_back({obj::kInterpolationPeriod, 1, DT::unsigned8, Need::write, "the loop period"});
    reqs.push_back({obj::kInterpolationPeriod, 2, DT::integer8, Need::write, "the loop period"});
    reqs.push_back({obj::kRatedTorque, 0, DT::unsigned32, Need::read, "the torque scaling"});
    reqs.push_back({obj::kMaxTorque, 0, DT::unsigned16, Need::read, "the torque limit"});
  }
  for (const Req& r : reqs) {
    if (auto e = check(r.index, r.sub, r.type, r.need, r.why)) return e;
  }
  for (const auto& [signal, spec] : device_units) {
    const UnitObjects u = unit_objects(spec);
    for (std::size_t i = 0; i < u.count; ++i) {
      const UnitObject& o = u.objects[i];
      if (auto e =
              check(o.index, o.sub, std::nullopt, Need::read, "a device unit of the signal map"))
        return e;
    }
  }
  for (const PdoLayout& p : layouts(role, pdos)) {
    const char* what = p.transmit ? "a TPDO the loop receives" : "the RPDO the loop sends";
    if (auto e = check(p.comm_index(), 1, DT::unsigned32, Need::write, what)) return e;
    if (auto e = check(p.comm_index(), 2, DT::unsigned8, Need::write, what)) return e;
    if (auto e = check(p.mapping_index(), 0, DT::unsigned8, Need::write, what)) return e;
    for (uint8_t i = 0; i < p.count; ++i) {
      const PdoEntry& pe = p.entries[i];
      if (auto e = check(p.mapping_index(), static_cast<uint8_t>(i + 1), DT::unsigned32,
                         Need::write, what)) {
        return e;
      }
      if (auto e = check(pe.index, pe.sub, std::nullopt, p.transmit ? Need::map_tx : Need::map_rx,
                         what)) {
        return e;
      }
      const EdsEntry* obj = eds.entry(pe.index, pe.sub);
      const auto size = size_of(obj->data_type);
      if (!size || *size * 8 != pe.bits) {
        return EdsError{eds.file, obj->line, object_text(pe.index, pe.sub),
                        std::string(to_string(obj->data_type)) + " does not fit the " +
                            std::to_string(pe.bits) + "-bit signal of " + what};
      }
    }
  }
  return std::nullopt;
}

}  // namespace rigdrive::hal
