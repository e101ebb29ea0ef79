#include "rigdrive/hal/codec/dbc.hpp"

#include <charconv>
#include <cmath>
#include <sstream>
#include <vector>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"

namespace rigdrive::hal {

namespace {

// The shortest text that reads back as the same double.
std::string num(double v) {
  char b[32];
  const auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

std::string node_name(NodeRole r) {
  switch (r) {
    case NodeRole::drive:
      return "Drive";
    case NodeRole::encoder:
      return "Encoder";
    case NodeRole::displacement:
      return "Displacement";
    case NodeRole::displacement_y:
      return "DisplacementY";
  }
  return "Node";
}

// Each signal's DBC name after its node's, as the hand-written rig.dbc named them.
std::string signal_name(Signal s) {
  switch (s) {
    case Signal::statusword:
      return "Statusword";
    case Signal::drive_position:
      return "PositionActual";
    case Signal::drive_velocity:
      return "VelocityActual";
    case Signal::torque_actual:
      return "TorqueActual";
    case Signal::controlword:
      return "Controlword";
    case Signal::target_torque:
      return "TargetTorque";
    case Signal::stator_angle:
      return "ThetaPosition";
    case Signal::stator_rate:
      return "ThetaVelocity";
    case Signal::rotor_x:
      return "RotorX";
    case Signal::rotor_y:
      return "RotorY";
  }
  return "Signal";
}

std::string dbc_unit(Signal s) {
  const std::string_view u = si_unit(s);
  return u == "N m" ? "N.m" : std::string(u);
}

struct Msg {
  uint32_t id;
  std::string text;
};

std::string all_nodes(NodeSet nodes) {
  std::string s;
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r)) s += (s.empty() ? "" : ",") + node_name(r);
  }
  return s;
}

std::string sg(const std::string& name, const std::string& mux, int start, int bits, bool is_signed,
               double factor, double lo, double hi, const std::string& unit,
               const std::string& receivers) {
  std::ostringstream o;
  o << " SG_ " << name << (mux.empty() ? "" : " " + mux) << " : " << start << '|' << bits << "@1"
    << (is_signed ? '-' : '+') << " (" << num(factor) << ",0) [" << num(lo) << '|' << num(hi)
    << "] \"" << unit << "\" " << receivers << '\n';
  return o.str();
}
// An unsigned raw field (factor 1): its range as an exact integer (2^56 - 1 is not a double).
std::string raw(const std::string& name, const std::string& mux, int start, int bits,
                const std::string& receivers) {
  const uint64_t hi = bits >= 64 ? ~uint64_t{0} : (uint64_t{1} << bits) - 1;
  std::ostringstream o;
  o << " SG_ " << name << (mux.empty() ? "" : " " + mux) << " : " << start << '|' << bits
    << "@1+ (1,0) [0|" << hi << "] \"\" " << receivers << '\n';
  return o.str();
}

// The SDO request (client) or response (server) channel of a node, multiplexed by its command.
std::string sdo_message(NodeRole r, uint8_t id, bool request) {
  const std::string n = (request ? "SDOrx_" : "SDOtx_") + node_name(r);
  const std::string rx = request ? node_name(r) : "Master";
  std::ostringstream o;
  o << "BO_ " << (request ? cob_sdo_rx(id) : cob_sdo_tx(id)) << ' ' << n << ": 8 "
    << (request ? "Master" : node_name(r)) << '\n';
  o << raw(n + (request ? "_CCS" : "_SCS"), "M", 5, 3, rx);
  // Initiate (download for a request, upload for a response): size flags, index, sub, data.
  const std::string init = request ? "Dl" : "Up";
  const std::string init_mux = request ? "m1" : "m2";
  o << raw(n + "_" + init + "SizeIndicated", init_mux, 0, 1, rx);
  o << raw(n + "_" + init + "Expedited", init_mux, 1, 1, rx);
  o << raw(n + "_" + init + "EmptyBytes", init_mux, 2, 2, rx);
  o << raw(n + "_" + init + "Index", init_mux, 8, 16, rx);
  o << raw(n + "_" + init + "Sub", init_mux, 24, 8, rx);
  o << raw(n + "_" + init + "Data", init_mux, 32, 32, rx);
  // The other initiate: upload request (index, sub) or download response (index, sub).
  const std::string other = request ? "Up" : "Dl";
  const std::string other_mux = request ? "m2" : "m3";
  o << raw(n + "_" + other + "Index", other_mux, 8, 16, rx);
  o << raw(n + "_" + other + "Sub", other_mux, 24, 8, rx);
  // Segments: the data-carrying one (download request / upload response, mux 0) and its answer.
  o << raw(n + "_" + init + "SegLast", "m0", 0, 1, rx);
  o << raw(n + "_" + init + "SegEmptyBytes", "m0", 1, 3, rx);
  o << raw(n + "_" + init + "SegToggle", "m0", 4, 1, rx);
  o << raw(n + "_" + init + "SegData", "m0", 8, 56, rx);
  o << raw(n + "_" + other + "SegToggle", request ? "m3" : "m1", 4, 1, rx);
  o << raw(n + "_AbortIndex", "m4", 8, 16, rx);
  o << raw(n + "_AbortSub", "m4", 24, 8, rx);
  o << raw(n + "_AbortCode", "m4", 32, 32, rx);
  return o.str();
}

}  // namespace

std::string dbc_text(const SignalMap& map, const PdoPlan& plan, const NodeIds& ids, NodeSet nodes,
                     const DbcTiming& timing) {
  std::ostringstream o;
  const std::string everyone = all_nodes(nodes);
  o << "VERSION \"rigdrive rig bus 1\"\n\n\nNS_ :\n\tNS_DESC_\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n"
       "\tBA_DEF_DEF_\n\tVAL_TABLE_\n\nBS_:\n\nBU_: Master";
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r)) o << ' ' << node_name(r);
  }
  o << "\n\n\n";
  o << "BO_ 0 NMT: 2 Master\n";
  o << sg("NMT_Command", "", 0, 8, false, 1, 1, 130, "", everyone);
  o << sg("NMT_TargetNode", "", 8, 8, false, 1, 0, 127, "", everyone) << '\n';
  o << "BO_ 128 SYNC: 1 Master\n" << sg("SYNC_Counter", "", 0, 8, false, 1, 1, 240, "", everyone);
  o << '\n';
  const auto emcy = [&](const std::string& who, uint8_t id, const std::string& rx) {
    o << "BO_ " << cob_emcy(id) << " EMCY_" << who << ": 8 " << who << '\n';
    o << raw("EMCY_" + who + "_ErrorCode", "", 0, 16, rx);
    o << raw("EMCY_" + who + "_ErrorRegister", "", 16, 8, rx);
    o << raw("EMCY_" + who + "_Vendor", "", 24, 40, rx) << '\n';
  };
  emcy("Master", ids.master, everyone);
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r)) emcy(node_name(r), node_id(ids, r), "Master");
  }
  // The map's PDOs.
  std::vector<std::string> comments;
  std::vector<std::string> send_types;
  for (const PdoLayout& p : plan) {
    if (!nodes.has(p.role)) continue;
    const uint32_t cob = p.cob_base + node_id(ids, p.role);
    const std::string pdo = std::string(p.transmit ? "TPDO" : "RPDO") + std::to_string(p.number);
    const std::string msg = node_name(p.role) + "_" + pdo;
    const std::string from = p.transmit ? node_name(p.role) : "Master";
    const std::string to = p.transmit ? "Master" : node_name(p.role);
    o << "BO_ " << cob << ' ' << msg << ": " << (p.total_bits() + 7) / 8 << ' ' << from << '\n';
    comments.push_back("CM_ BO_ " + std::to_string(cob) + " \"" + node_name(p.role) + " " + pdo +
                       " (0x" +
                       [&] {
                         char b[8];
                         std::snprintf(b, sizeof b, "%X", p.cob_base);
                         return std::string(b);
                       }() +
                       "+id), " +
                       (p.transmit ? "synchronous, every SYNC."
                                   : "sent by the master once per period after the sensor PDOs.") +
                       "\"");
    send_types.push_back("BA_ \"GenMsgSendType\" BO_ " + std::to_string(cob) + " \"" +
                         (p.transmit ? "Sync" : "Cyclic") + "\"");
    unsigned bit = 0;
    for (uint8_t i = 0; i < p.count; ++i) {
      const PdoEntry& e = p.entries[i];
      for (const Signal s : kSignals) {
        const SignalSpec& sp = map[s];
        if (!sp.mapped || sp.node != p.role || sp.index != e.index || sp.sub != e.sub) continue;
        const bool sgn = is_signed(sp.type);
        const bool word = s == Signal::statusword || s == Signal::controlword;
        const double type_lo = sgn ? -std::ldexp(1.0, e.bits - 1) : 0.0;
        const double type_hi =
            sgn ? std::ldexp(1.0, e.bits - 1) - 1.0 : std::ldexp(1.0, e.bits) - 1.0;
        const double lo_count = sp.max_abs > 0 ? -static_cast<double>(sp.max_abs) : type_lo;
        const double hi_count = sp.max_abs > 0 ? static_cast<double>(sp.max_abs) : type_hi;
        const double f = word ? 1.0 : sp.sign * sp.scale;
        double lo = word ? type_lo : lo_count * f + sp.offset;
        double hi = word ? type_hi : hi_count * f + sp.offset;
        if (lo > hi) std::swap(lo, hi);
        const std::string name = node_name(p.role) + "_" + signal_name(s);
        o << sg(name, "", static_cast<int>(bit), e.bits, sgn, f, lo, hi, word ? "" : dbc_unit(s),
                to);
        std::string what = "Object " + hex_text(sp.index, 4) + " sub " + std::to_string(sp.sub) +
                           " (" + std::string(to_string(s)) + ")";
        if (sp.device_unit != DeviceUnit::none)
          what += "; the device's unit (" + std::string(to_string(sp.device_unit)) +
                  "), read at boot: the factor is the EDS default where the config names one";
        comments.push_back("CM_ SG_ " + std::to_string(cob) + " " + name + " \"" + what + ".\"");
        break;
      }
      bit += e.bits;
    }
    o << '\n';
  }
  const auto heartbeat = [&](const std::string& who, uint8_t id, const std::string& rx) {
    o << "BO_ " << cob_heartbeat(id) << " Heartbeat_" << who << ": 1 " << who << '\n';
    o << sg("Heartbeat_" + who + "_State", "", 0, 8, false, 1, 0, 127, "", rx) << '\n';
  };
  heartbeat("Master", ids.master, everyone);
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r)) heartbeat(node_name(r), node_id(ids, r), "Master");
  }
  for (const NodeRole r : kNodeRoles) {
    if (!nodes.has(r)) continue;
    o << sdo_message(r, node_id(ids, r), true) << '\n';
    o << sdo_message(r, node_id(ids, r), false) << '\n';
  }
  o << "CM_ \"Rig bus of rigdrive (CANopen CiA 301/402 subset), generated from the signal map by "
       "`rigdrive dbc`. Little-endian signals. See docs/can-protocol.md.\";\n";
  o << "CM_ BU_ Master \"rigdrived: NMT master, SYNC producer, heartbeat producer.\";\n";
  o << "CM_ BO_ 0 \"NMT module control. TargetNode 0 = all nodes.\";\n";
  o << "CM_ BO_ 128 \"SYNC, once per control period; the counter runs 1..240. Synchronous TPDOs "
       "answer every SYNC.\";\n";
  for (const std::string& c : comments) o << c << ";\n";
  o << "CM_ SG_ 0 NMT_Command \"1 start, 2 stop, 128 enter pre-operational, 129 reset node, 130 "
       "reset communication.\";\n\n";
  o << "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\nBA_DEF_ BO_ \"GenMsgSendType\" STRING ;\n"
       "BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\nBA_DEF_DEF_ \"GenMsgSendType\" \"\";\n";
  const auto cycle = [&](uint32_t id, int ms) {
    if (ms > 0) o << "BA_ \"GenMsgCycleTime\" BO_ " << id << ' ' << ms << ";\n";
  };
  cycle(kCobSync, timing.sync_period_ms);
  cycle(cob_heartbeat(ids.master), timing.master_heartbeat_ms);
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r)) cycle(cob_heartbeat(node_id(ids, r)), timing.node_heartbeat_ms);
  }
  for (const std::string& t : send_types) o << t << ";\n";
  o << '\n';
  const std::string states =
      " 0 \"boot_up\" 4 \"stopped\" 5 \"operational\" 127 \"pre_operational\" ;\n";
  o << "VAL_ 0 NMT_Command 1 \"start\" 2 \"stop\" 128 \"enter_pre_operational\" 129 "
       "\"reset_node\" 130 \"reset_communication\" ;\n";
  o << "VAL_ " << cob_heartbeat(ids.master) << " Heartbeat_Master_State" << states;
  for (const NodeRole r : kNodeRoles) {
    if (nodes.has(r))
      o << "VAL_ " << cob_heartbeat(node_id(ids, r)) << " Heartbeat_" << node_name(r) << "_State"
        << states;
  }
  std::string aborts;
  for (const uint32_t c : sdo_abort_codes())
    aborts += " " + std::to_string(c) + " \"" + std::string(sdo_abort_text(c)) + "\"";
  for (const NodeRole r : kNodeRoles) {
    if (!nodes.has(r)) continue;
    const uint8_t id = node_id(ids, r);
    o << "VAL_ " << cob_sdo_rx(id) << " SDOrx_" << node_name(r)
      << "_CCS 0 \"download_segment\" 1 \"initiate_download\" 2 \"initiate_upload\" 3 "
         "\"upload_segment\" 4 \"abort\" 5 \"block_upload\" 6 \"block_download\" ;\n";
    o << "VAL_ " << cob_sdo_rx(id) << " SDOrx_" << node_name(r) << "_AbortCode" << aborts << " ;\n";
    o << "VAL_ " << cob_sdo_tx(id) << " SDOtx_" << node_name(r)
      << "_SCS 0 \"upload_segment\" 1 \"download_segment\" 2 \"initiate_upload\" 3 "
         "\"initiate_download\" 4 \"abort\" 5 \"block_download\" 6 \"block_upload\" ;\n";
    o << "VAL_ " << cob_sdo_tx(id) << " SDOtx_" << node_name(r) << "_AbortCode" << aborts << " ;\n";
  }
  return o.str();
}

}  // namespace rigdrive::hal
