// The bus time of the loop's cycle. A CAN bus has a bit rate: every SYNC, PDO and heartbeat takes
// its bits on the wire, and a period too short for them cannot be kept whatever the CPU does
// (at 500 kbit/s the rig's cycle needs 1.33 ms). Pure arithmetic; rigdrived's config check
// refuses a period whose worst-case load passes kMaxBusLoad, and status shows the load measured.
#pragma once

#include <cstdint>

#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"

namespace rigdrive::hal {

// Worst-case bits on the wire of one CAN 2.0A (11-bit identifier) data frame with `dlc` data
// bytes, the 3-bit interframe space included. 34 + 8·dlc bits (start of frame to CRC) are
// stuffed, at worst one stuff bit per 4 bits after the first; 13 are not (CRC delimiter, ACK
// slot and delimiter, end of frame, interframe space). Davis, Burns, Bril and Lukkien, "Controller
// Area Network (CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems
// 35 (2007), eq. (1): 8 bytes are 111 bits unstuffed, 135 at worst.
constexpr int can_frame_bits(int dlc, bool worst_case_stuffing = true) noexcept {
  const int stuffed_region = 34 + 8 * dlc;
  return stuffed_region + 13 + (worst_case_stuffing ? (stuffed_region - 1) / 4 : 0);
}

inline constexpr double kMaxBusLoad = 0.7;  // the config check's limit (room for SDO, EMCY, jitter)

// The frames of one loop cycle on the rig's bus: the SYNC (with its counter: 1 byte), every PDO
// of the nodes present in the layout (kRigPdos; TPDOs and the drive's RPDO), and the heartbeats
// of the nodes and the master, as bits per second at their periods (0 ms = off).
struct CycleTraffic {
  int frames_per_cycle = 0;
  int bits_per_cycle = 0;           // worst case
  double heartbeat_bits_per_s = 0;  // worst case
};
// pdos: any range of PdoLayout (the signal map's plan, or kRigPdos).
template <typename Pdos>
constexpr CycleTraffic cycle_traffic_of(const Pdos& pdos, NodeSet nodes, int node_heartbeat_ms,
                                        int master_heartbeat_ms) noexcept {
  CycleTraffic t;
  t.frames_per_cycle = 1;
  t.bits_per_cycle = can_frame_bits(1);  // SYNC with counter
  for (const PdoLayout& p : pdos) {
    if (!nodes.has(p.role)) continue;
    ++t.frames_per_cycle;
    t.bits_per_cycle += can_frame_bits(static_cast<int>((p.total_bits() + 7) / 8));
  }
  int node_count = 0;
  for (const NodeRole r : kNodeRoles) node_count += nodes.has(r) ? 1 : 0;
  const double hb_bits = can_frame_bits(1);
  if (node_heartbeat_ms > 0)
    t.heartbeat_bits_per_s += node_count * hb_bits * 1000.0 / node_heartbeat_ms;
  if (master_heartbeat_ms > 0) t.heartbeat_bits_per_s += hb_bits * 1000.0 / master_heartbeat_ms;
  return t;
}
// The rigdrive layout's cycle (kRigPdos).
constexpr CycleTraffic cycle_traffic(NodeSet nodes, int node_heartbeat_ms,
                                     int master_heartbeat_ms) noexcept {
  return cycle_traffic_of(kRigPdos, nodes, node_heartbeat_ms, master_heartbeat_ms);
}
// The cycle of a signal map's plan.
inline CycleTraffic cycle_traffic(const PdoPlan& plan, NodeSet nodes, int node_heartbeat_ms,
                                  int master_heartbeat_ms) noexcept {
  return cycle_traffic_of(plan, nodes, node_heartbeat_ms, master_heartbeat_ms);
}

struct BusLoad {
  double bus_time_ns = 0;          // worst case per period: the cycle's frames + heartbeats' share
  double load = 0;                 // bus_time_ns / period
  int64_t shortest_period_ns = 0;  // the shortest period whose load is at most max_load
};
constexpr BusLoad bus_load(const CycleTraffic& t, int64_t period_ns, int bitrate_bit_s,
                           double max_load = kMaxBusLoad) noexcept {
  BusLoad b;
  const double bit_ns = 1e9 / bitrate_bit_s;
  const double period_s = static_cast<double>(period_ns) * 1e-9;
  b.bus_time_ns = (t.bits_per_cycle + t.heartbeat_bits_per_s * period_s) * bit_ns;
  b.load = b.bus_time_ns / static_cast<double>(period_ns);
  // load(T) = (C + H T) / (R T) <= L  <=>  T >= C / (R L - H)
  const double room = bitrate_bit_s * max_load - t.heartbeat_bits_per_s;
  const double shortest_s = room > 0 ? t.bits_per_cycle / room : 1e9;
  b.shortest_period_ns = static_cast<int64_t>(shortest_s * 1e9) + 1;
  return b;
}

}  // namespace rigdrive::hal
