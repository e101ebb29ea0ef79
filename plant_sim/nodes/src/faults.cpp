#include "rigdrive/plant/nodes/faults.hpp"

#include <linux/can/error.h>

#include <charconv>
#include <cmath>
#include <numbers>
#include <sstream>
#include <vector>

namespace rigdrive::plant::nodes {

namespace {

std::vector<std::string_view> words(std::string_view s) {
  std::vector<std::string_view> w;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r' || s[i] == '\n')) ++i;
    std::size_t j = i;
    while (j < s.size() && !(s[j] == ' ' || s[j] == '\t' || s[j] == '\r' || s[j] == '\n')) ++j;
    if (j > i) w.push_back(s.substr(i, j - i));
    i = j;
  }
  return w;
}

std::optional<std::string> number(std::string_view w, std::string_view what, double& out) {
  const auto* end = w.data() + w.size();
  auto [p, ec] = std::from_chars(w.data(), end, out);
  if (w.empty() || ec != std::errc() || p != end || !std::isfinite(out)) {
    return std::string(what) + ": not a finite number: '" + std::string(w) + "'";
  }
  return std::nullopt;
}

// An unsigned integer, decimal or 0x-hex, up to `max`.
std::optional<std::string> unsigned_of(std::string_view w, std::string_view what, uint64_t max,
                                       double& out) {
  int base = 10;
  std::string_view digits = w;
  if (digits.starts_with("0x") || digits.starts_with("0X")) {
    base = 16;
    digits.remove_prefix(2);
  }
  uint64_t v = 0;
  const auto* end = digits.data() + digits.size();
  auto [p, ec] = std::from_chars(digits.data(), end, v, base);
  if (digits.empty() || ec != std::errc() || p != end || v > max) {
    return std::string(what) + ": not an integer in 0.." + std::to_string(max) + ": '" +
           std::string(w) + "'";
  }
  out = static_cast<double>(v);
  return std::nullopt;
}

std::optional<std::string> node_of(std::string_view w, bool allow_all, int& out) {
  if (const auto role = hal::node_role_from_string(w))
    out = static_cast<int>(hal::index(*role));
  else if (allow_all && w == "all")
    out = -1;
  else {
    return "unknown node '" + std::string(w) + "' (drive, encoder, displacement" +
           (allow_all ? ", all)" : ")");
  }
  return std::nullopt;
}

const char* kUsage =
    "commands: heartbeat NODE off|on; freeze NODE; unfreeze NODE; noise NODE STD SECONDS; "
    "drop FRACTION; error-frame passive|busoff|restarted|active; disturbance NM | disturbance "
    "sine AMP_NM FREQ_HZ | disturbance off; drive-fault; reboot NODE; sdo NODE normal|silent|late "
    "MS; sdo-abort NODE INDEX [CODE] | sdo-abort NODE off; identity NODE PRODUCT_CODE | identity "
    "NODE off; status";

// "'WORD' takes N argument(s), got M; <usage>". Built by appending: GCC 12 at -O3 reports a
// false -Wrestrict (PR 105329) for `"'" + std::string(word) + ...`, which inserts at the front.
std::string arity_error(std::string_view word, std::size_t want, std::size_t got) {
  std::string m;
  m.reserve(word.size() + std::char_traits<char>::length(kUsage) + 48);
  m += '\'';
  m.append(word);
  m += "' takes ";
  m += std::to_string(want);
  m += " argument(s), got ";
  m += std::to_string(got);
  m += "; ";
  m += kUsage;
  return m;
}

}  // namespace

std::optional<std::string> parse_fault_command(std::string_view text, FaultCommand& out) {
  using K = FaultCommand::Kind;
  const auto w = words(text);
  if (w.empty()) return std::string("empty fault command; ") + kUsage;
  FaultCommand c;
  auto need = [&](std::size_t n) -> std::optional<std::string> {
    if (w.size() != n) return arity_error(w[0], n - 1, w.size() - 1);
    return std::nullopt;
  };
  if (w[0] == "heartbeat") {
    if (auto e = need(3)) return e;
    if (auto e = node_of(w[1], true, c.node)) return e;
    if (w[2] == "off")
      c.kind = K::heartbeat_off;
    else if (w[2] == "on")
      c.kind = K::heartbeat_on;
    else
      return "heartbeat: expected off or on, got '" + std::string(w[2]) + "'";
  } else if (w[0] == "freeze" || w[0] == "unfreeze") {
    if (auto e = need(2)) return e;
    if (auto e = node_of(w[1], true, c.node)) return e;
    c.kind = w[0] == "freeze" ? K::freeze : K::unfreeze;
  } else if (w[0] == "noise") {
    if (auto e = need(4)) return e;
    if (auto e = node_of(w[1], true, c.node)) return e;
    if (auto e = number(w[2], "noise STD", c.a)) return e;
    if (auto e = number(w[3], "noise SECONDS", c.b)) return e;
    if (c.a < 0 || c.b < 0) return std::string("noise: STD and SECONDS must be >= 0");
    c.kind = K::noise;
  } else if (w[0] == "drop") {
    if (auto e = need(2)) return e;
    if (auto e = number(w[1], "drop FRACTION", c.a)) return e;
    if (c.a < 0 || c.a > 1) return std::string("drop: FRACTION must be in 0..1");
    c.kind = K::drop;
  } else if (w[0] == "error-frame") {
    if (auto e = need(2)) return e;
    if (w[1] == "passive")
      c.error_state = hal::BusState::error_passive;
    else if (w[1] == "busoff")
      c.error_state = hal::BusState::bus_off;
    else if (w[1] == "restarted")
      c.error_state = hal::BusState::restarted;
    else if (w[1] == "active")
      c.error_state = hal::BusState::error_active;
    else
      return "error-frame: expected passive, busoff, restarted or active, got '" +
             std::string(w[1]) + "'";
    c.kind = K::error_frame;
  } else if (w[0] == "disturbance") {
    if (w.size() == 2 && w[1] == "off") {
      c.kind = K::disturbance_off;
    } else if (w.size() == 4 && w[1] == "sine") {
      if (auto e = number(w[2], "disturbance sine AMP_NM", c.a)) return e;
      if (auto e = number(w[3], "disturbance sine FREQ_HZ", c.b)) return e;
      if (c.b < 0) return std::string("disturbance sine: FREQ_HZ must be >= 0");
      c.kind = K::disturbance_sine;
    } else if (w.size() == 2) {
      if (auto e = number(w[1], "disturbance NM", c.a)) return e;
      c.kind = K::disturbance_constant;
    } else {
      return std::string("disturbance: expected NM, 'sine AMP_NM FREQ_HZ' or 'off'");
    }
    if (std::abs(c.a) > 1.0) return std::string("disturbance: |torque| must be <= 1 N*m");
  } else if (w[0] == "drive-fault") {
    if (auto e = need(1)) return e;
    c.kind = K::drive_fault;
  } else if (w[0] == "reboot") {
    if (auto e = need(2)) return e;
    if (auto e = node_of(w[1], true, c.node)) return e;
    c.kind = K::reboot;
  } else if (w[0] == "sdo") {
    if (w.size() < 3) return arity_error(w[0], 2, w.size() - 1);
    if (auto e = node_of(w[1], true, c.node)) return e;
    if (w[2] == "late") {
      if (auto e = need(4)) return e;
      if (auto e = unsigned_of(w[3], "sdo late MS", 60'000, c.a)) return e;
      c.kind = K::sdo_late;
    } else if (w[2] == "silent" || w[2] == "normal") {
      if (auto e = need(3)) return e;
      c.kind = w[2] == "silent" ? K::sdo_silent : K::sdo_normal;
    } else {
      return "sdo: expected normal, silent or late MS, got '" + std::string(w[2]) + "'";
    }
  } else if (w[0] == "sdo-abort") {
    if (w.size() < 3 || w.size() > 4) return arity_error(w[0], 2, w.size() - 1);
    if (auto e = node_of(w[1], true, c.node)) return e;
    if (w[2] == "off" && w.size() == 3) {
      c.kind = K::sdo_abort_off;
    } else {
      if (auto e = unsigned_of(w[2], "sdo-abort INDEX", 0xFFFF, c.a)) return e;
      if (c.a == 0) return std::string("sdo-abort: INDEX must not be 0");
      c.b = 0x08000000;  // general error (CiA 301 table 22)
      if (w.size() == 4) {
        if (auto e = unsigned_of(w[3], "sdo-abort CODE", 0xFFFFFFFF, c.b)) return e;
      }
      c.kind = K::sdo_abort;
    }
  } else if (w[0] == "identity") {
    if (auto e = need(3)) return e;
    if (auto e = node_of(w[1], true, c.node)) return e;
    if (w[2] == "off") {
      c.kind = K::identity_off;
    } else {
      if (auto e = unsigned_of(w[2], "identity PRODUCT_CODE", 0xFFFFFFFF, c.a)) return e;
      if (c.a == 0) return std::string("identity: PRODUCT_CODE must not be 0 (use 'off')");
      c.kind = K::identity;
    }
  } else if (w[0] == "status") {
    if (auto e = need(1)) return e;
    c.kind = K::status;
  } else {
    return "unknown fault command '" + std::string(w[0]) + "'; " + kUsage;
  }
  out = c;
  return std::nullopt;
}

std::optional<std::string> parse_timed_fault(std::string_view text, TimedFault& out) {
  const auto colon = text.find(':');
  if (colon == std::string_view::npos) {
    return "--fault '" + std::string(text) + "': expected T:COMMAND (e.g. 0.5:freeze encoder)";
  }
  TimedFault t;
  if (auto e = number(text.substr(0, colon), "--fault time", t.at_s)) return e;
  if (t.at_s < 0) return std::string("--fault time must be >= 0");
  if (auto e = parse_fault_command(text.substr(colon + 1), t.command)) return "--fault: " + *e;
  if (t.command.kind == FaultCommand::Kind::status) {
    return std::string("--fault: 'status' is only for the control socket");
  }
  out = t;
  return std::nullopt;
}

double Disturbance::torque_at(double t_s) const noexcept {
  return constant_nm +
         sine_amplitude_nm * std::sin(2.0 * std::numbers::pi * sine_frequency_hz * t_s);
}

hal::CanFrame error_frame_for(hal::BusState state) noexcept {
  hal::CanFrame f;
  f.flags = hal::kFrameError;
  f.dlc = 8;
  switch (state) {
    case hal::BusState::error_passive:
      f.id = CAN_ERR_CRTL;
      f.data[1] = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE;
      break;
    case hal::BusState::bus_off:
      f.id = CAN_ERR_BUSOFF;
      break;
    case hal::BusState::restarted:
      f.id = CAN_ERR_RESTARTED;
      break;
    case hal::BusState::error_active:
      f.id = CAN_ERR_CRTL;
      f.data[1] = CAN_ERR_CRTL_ACTIVE;
      break;
  }
  return f;
}

std::string apply_fault(const FaultCommand& c, RigNodes& nodes, Disturbance& d, hal::CanBus& bus,
                        int64_t now_ns, double t_s) {
  using K = FaultCommand::Kind;
  FaultState& f = nodes.faults();
  auto each = [&](auto fn) {
    for (int i = 0; i < kNodeCount; ++i) {
      if (c.node < 0 || c.node == i) fn(i);
    }
  };
  switch (c.kind) {
    case K::heartbeat_off:
      each([&](int i) { f.heartbeat_stopped[i] = true; });
      break;
    case K::heartbeat_on:
      each([&](int i) { f.heartbeat_stopped[i] = false; });
      break;
    case K::freeze:
      each([&](int i) { f.frozen[i] = true; });
      break;
    case K::unfreeze:
      each([&](int i) { f.frozen[i] = false; });
      break;
    case K::noise:
      each([&](int i) {
        f.noise_burst_std[i] = c.a;
        f.noise_burst_until_ns[i] = now_ns + static_cast<int64_t>(c.b * 1e9);
      });
      break;
    case K::drop:
      f.drop_fraction = c.a;
      break;
    case K::error_frame:
      if (bus.send(error_frame_for(c.error_state)) != hal::SendResult::ok) {
        return "error: could not send the error frame (bus refused it)";
      }
      break;
    case K::disturbance_constant:
      d.constant_nm = c.a;
      d.sine_amplitude_nm = 0;
      break;
    case K::disturbance_sine:
      d.constant_nm = 0;
      d.sine_amplitude_nm = c.a;
      d.sine_frequency_hz = c.b;
      break;
    case K::disturbance_off:
      d = Disturbance{};
      break;
    case K::drive_fault:
      nodes.fault_drive();
      break;
    case K::reboot:
      each([&](int i) { nodes.reboot(static_cast<NodeKind>(i), now_ns); });
      break;
    case K::sdo_normal:
    case K::sdo_silent:
    case K::sdo_late:
    case K::sdo_abort:
    case K::sdo_abort_off:
    case K::identity:
    case K::identity_off:
      if (!nodes.canopen()) return "error: SDO faults need CANopen slaves (--canopen-eds)";
      each([&](int i) {
        SdoFault s = f.sdo[i];
        switch (c.kind) {
          case K::sdo_normal:
            s.mode = SdoFault::Mode::normal;
            break;
          case K::sdo_silent:
            s.mode = SdoFault::Mode::silent;
            break;
          case K::sdo_late:
            s.mode = SdoFault::Mode::late;
            s.late_ns = static_cast<int64_t>(c.a) * 1'000'000;
            break;
          case K::sdo_abort:
            s.abort_index = static_cast<uint16_t>(c.a);
            s.abort_code = static_cast<uint32_t>(c.b);
            break;
          case K::sdo_abort_off:
            s.abort_index = 0;
            break;
          case K::identity:
            s.product_code = static_cast<uint32_t>(c.a);
            break;
          default:  // identity_off: the EDS default comes back with the next reset
            s.product_code = 0;
            break;
        }
        nodes.set_sdo_fault(static_cast<NodeKind>(i), s);
      });
      break;
    case K::status: {
      std::ostringstream s;
      s << "t=" << t_s << " drive=" << hal::cia402::to_string(nodes.drive().state())
        << " torque_nm=" << nodes.applied_torque_nm();
      for (const NodeKind k : kNodeKinds) {
        s << ' ' << to_string(k) << '=' << hal::to_string(nodes.nmt(k).state())
          << (f.heartbeat_stopped[index(k)] ? ",hb-off" : "")
          << (f.frozen[index(k)] ? ",frozen" : "");
      }
      s << " drop=" << f.drop_fraction << " disturbance_nm=" << d.torque_at(t_s)
        << " syncs=" << nodes.stats().syncs << " tpdos=" << nodes.stats().tpdos_sent;
      return s.str();
    }
  }
  return "ok";
}

}  // namespace rigdrive::plant::nodes
