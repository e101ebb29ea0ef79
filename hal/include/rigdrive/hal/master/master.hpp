// The rig's CANopen master on the RT path (the shape of lely-core's master + drivers and
// ros2_control's hardware interface): it owns the bus end and everything that is CANopen about
// it — SYNC production, our heartbeat, the heartbeat consumer with a per-node timeout, NMT
// (start all, repeated for a node that reboots), EMCY reception, the stale-PDO rule and the
// decoding of every frame — and hands each node's PDOs to that node's driver
// (node_drivers.hpp), which turns them into signals; the drive's driver turns the torque and
// the CiA 402 goal into its RPDO. The RT loop keeps the cycle and calls, per period:
//
//   send_sync(counter)      SYNC (+ our heartbeat when due)
//   read(until)             frames until every sensor PDO of this SYNC is in or until passes
//   update_health(t)        heartbeat ages → NodeStatus::alive
//   drive()/encoder()/...   the signals of this cycle
//   maintain_nmt(...)       NMT start (and its retry)
//   write(goal, torque)     the drive's RPDO
//
// SDO transfers do not run here: the boot (master/node_boot.hpp, boot_node, sequenced by the
// BootService in boot_service.hpp) and commissioning transfers run on non-RT threads through the
// master's SDO relay (sdo_relay.hpp): relay_sdo() sends a queued request in the loop's non-RT
// phase, read() hands a transfer's answers back before they are decoded. Nodes not yet (re)booted
// by SDO are marked with set_node_booted(): no NMT start goes out while one is unbooted.
//
// Everything is noexcept and allocation-free; the only blocking call is the bus receive with a
// deadline. One thread (the RT thread) calls all of it, except set_node_booted / all_booted.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <optional>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/canopen/sdo_relay.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"
#include "rigdrive/hal/master/node_drivers.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

struct MasterParams {
  NodeIds ids;
  NodeSet nodes{};  // the roles present: an absent one is not awaited, supervised or started
  scaling::TorqueScale torque_scale{};  // the drive's torque unit (motor side)
  // The signal map's table (codec/signal_map.hpp); nullopt: the rigdrive layout for ids and nodes.
  // Its gear turns the drive's units into the string's, the torque unit's included.
  std::optional<SignalTable> signals;
  // Heartbeat consumer time per node (by NodeRole, as a CiA 301 0x1016 entry per node): a node
  // whose last heartbeat is older than its time is not alive.
  std::array<int64_t, kNodeRoleCount> heartbeat_timeout_ns{500'000'000, 500'000'000, 500'000'000,
                                                           500'000'000};
  int64_t master_heartbeat_ns = 100'000'000;  // our own heartbeat producer time (0 = off)
};

// What the master knows of one node (heartbeat consumer, NMT, EMCY).
struct NodeStatus {
  int64_t last_heartbeat_ns = 0;  // 0 = never
  uint8_t nmt_state = 0xFF;       // last heartbeat state byte (0xFF = none); a PDO says 0x05
  bool alive = false;             // heartbeat within its node's timeout (update_health)
  uint64_t boot_ups = 0;
  uint16_t last_emcy_code = 0;
  uint64_t emcys = 0;
};

enum class MasterEventKind : uint8_t {
  boot_up,        // a = node role index
  emcy,           // a = node role index, b = error code
  send_failed,    // a = SendResult, b = COB-ID
  receive_error,  // a = errno
};
struct MasterEvent {
  MasterEventKind kind;
  int64_t t_ns;
  uint32_t a = 0, b = 0;
};

// Plain function pointers, so the RT path neither allocates nor throws through them.
struct MasterHooks {
  void* ctx = nullptr;
  int64_t (*now_ns)(void* ctx) = nullptr;  // nullptr: CLOCK_MONOTONIC
  void (*on_event)(void* ctx, const MasterEvent& e) noexcept = nullptr;
};

class Master {
 public:
  // The bus must outlive the master.
  Master(const MasterParams& params, CanBus& bus, MasterHooks hooks = {}) noexcept;
  Master(const Master&) = delete;
  Master& operator=(const Master&) = delete;

  // ---- write side ----
  // SYNC with counter (1..240, 0 = none); then our heartbeat if its time came by t_ns (events
  // and the heartbeat's schedule use t_ns, the cycle's deadline). The sensor PDOs that count
  // for this cycle are those received from now on.
  void send_sync(uint8_t counter, int64_t t_ns) noexcept;
  // The drive's RPDO: controlword towards goal, torque in N m (Cia402DriveDriver::write).
  void write(cia402::Goal goal, double torque_nm, int64_t t_ns) noexcept;
  // NMT start of all nodes when start_now, or when retry and a node is not operational and the
  // last start is at least kNmtRetryCycles cycles old; never while a node is not booted by SDO.
  void maintain_nmt(bool start_now, bool retry, uint64_t cycle, int64_t t_ns) noexcept;
  static constexpr uint64_t kNmtRetryCycles = 10;
  // Any frame; a failure is counted and reported as an event.
  void send(const CanFrame& f, int64_t t_ns) noexcept;
  // The SDO relay's next request, if one is queued: sent when allowed (the loop does not control
  // the drive), else dropped and counted as refused. At most one per call (per cycle).
  void relay_sdo(bool allowed, int64_t t_ns) noexcept;

  // ---- read side ----
  // Clears the drivers' fresh flags, then takes frames until every sensor PDO of this SYNC is
  // in or until_ns passes, then at most 16 more without waiting (heartbeats, EMCY). False on a
  // receive error (counted, reported with t_ns).
  bool read(int64_t until_ns, int64_t t_ns) noexcept;
  // One received frame at now_ns (read() calls it; tests feed frames directly).
  void handle(const CanFrame& f, int64_t now_ns) noexcept;
  // Every sensor PDO of this cycle is in (drive TPDO1 and 2, encoder, displacement; of the
  // roles present).
  [[nodiscard]] bool samples_complete() const noexcept;
  // Heartbeat consumer: each present node's alive flag at t_ns. True when every one is alive.
  bool update_health(int64_t t_ns) noexcept;
  // 0x0000 "error reset" clears it; so does clear_emcy() (a restart of the nodes).
  [[nodiscard]] bool emcy_active() const noexcept { return emcy_active_; }
  void clear_emcy() noexcept { emcy_active_ = false; }

  [[nodiscard]] const Cia402DriveDriver& drive() const noexcept { return drive_; }
  [[nodiscard]] const EncoderDriver& encoder() const noexcept { return encoder_; }
  [[nodiscard]] const DisplacementDriver& displacement() const noexcept { return displacement_; }
  [[nodiscard]] const NodeStatus& node(NodeRole r) const noexcept { return nodes_[index(r)]; }
  [[nodiscard]] const std::array<NodeStatus, kNodeRoleCount>& nodes() const noexcept {
    return nodes_;
  }
  [[nodiscard]] bool any_not_operational() const noexcept;  // of the roles present
  [[nodiscard]] NodeSet present() const noexcept { return present_; }

  // ---- SDO (non-RT clients: the boot service, commissioning) ----
  [[nodiscard]] SdoRelay& sdo_relay() noexcept { return relay_; }
  [[nodiscard]] const SdoRelay& sdo_relay() const noexcept { return relay_; }
  // ---- SDO boot hand-off (any thread) ----
  // An absent role counts as booted whatever it is told.
  void set_node_booted(NodeRole role, bool booted) noexcept;
  // The drive's torque unit as its boot read it (0x6076 rated torque in mN m, 0x6072 max torque
  // in per mille): taken over by the RT thread at its next SYNC or RPDO. Post it before marking
  // the drive booted, so that no torque is ever converted with the old unit once it is.
  void post_torque_unit(uint32_t rated_mnm, uint16_t max_permille) noexcept;
  // A scale the boot read from a device (signal_map.hpp device_scale, motor side): taken over by
  // the RT thread at its next SYNC. Post before marking the node booted.
  void post_device_scale(Signal s, double motor_side_scale) noexcept;
  // The table the RT thread decodes with (its scales as last taken).
  [[nodiscard]] const SignalTable& signal_table() const noexcept { return table_; }
  [[nodiscard]] bool all_booted() const noexcept {
    return unbooted_mask_.load(std::memory_order_acquire) == 0;
  }

  // ---- counters ----
  [[nodiscard]] const DecodeCounters& decode_counters() const noexcept { return counters_; }
  [[nodiscard]] uint64_t stale_pdos() const noexcept { return stale_pdos_; }
  // Worst-case wire bits (bus_budget.hpp) of every frame sent and received: the load the
  // master sees (frames other nodes exchange past the receive filter are not in it).
  [[nodiscard]] uint64_t wire_bits() const noexcept { return wire_bits_; }
  [[nodiscard]] uint64_t send_failures() const noexcept { return send_failures_; }
  [[nodiscard]] uint64_t receive_errors() const noexcept { return receive_errors_; }
  [[nodiscard]] int64_t sync_t_ns() const noexcept { return sync_t_ns_; }
  [[nodiscard]] BusState bus_state() const noexcept { return bus_.bus_state(); }
  [[nodiscard]] BusCounters bus_counters() const noexcept { return bus_.counters(); }
  [[nodiscard]] const NodeIds& ids() const noexcept { return ids_; }

 private:
  [[nodiscard]] int64_t now() const noexcept;
  void emit(const MasterEvent& e) noexcept;
  // The role whose node id is id, or -1.
  [[nodiscard]] int role_of(uint8_t id) const noexcept;
  void on_heartbeat(const HeartbeatMessage& hb, int64_t now_ns) noexcept;
  void on_emcy(const EmcyMessage& em, int64_t now_ns) noexcept;
  // A PDO proves its node is operational even before its next heartbeat says so.
  void mark_operational(NodeRole r) noexcept;
  void take_torque_unit() noexcept;    // RT: a posted unit, if any
  void take_device_scales() noexcept;  // RT: posted scales, if any
  void count(DecodeError e) noexcept;
  // A PDO of the signal map (rx slot n): unpacked, checked, handed to its node's driver.
  void on_pdo(int n, const CanFrame& f, int64_t now_ns) noexcept;

  NodeIds ids_;
  NodeSet present_;
  std::array<int64_t, kNodeRoleCount> heartbeat_timeout_ns_;
  int64_t master_hb_ns_;
  CanBus& bus_;
  MasterHooks hooks_;
  DecodeCounters counters_{};
  SignalTable table_;
  uint32_t fresh_slots_ = 0;  // bit per rx slot of table_: received this cycle
  uint32_t all_slots_ = 0;    // the rx slots of the roles present
  Cia402DriveDriver drive_;
  EncoderDriver encoder_;
  DisplacementDriver displacement_;
  std::array<NodeStatus, kNodeRoleCount> nodes_{};
  SdoRelay relay_;
  bool emcy_active_ = false;
  int64_t sync_t_ns_ = 0;  // when this cycle's SYNC was sent
  int64_t last_master_hb_ns_ = 0;
  uint64_t last_nmt_start_cycle_ = 0;
  uint64_t stale_pdos_ = 0;
  uint64_t wire_bits_ = 0;
  uint64_t send_failures_ = 0;
  uint64_t receive_errors_ = 0;
  std::atomic<uint8_t> unbooted_mask_{0};  // bit per NodeRole: not (re)booted by SDO
  // bit 63: posted; bits 16..47 rated torque [mN m]; bits 0..15 max torque [per mille]
  std::atomic<uint64_t> posted_torque_unit_{0};
  std::array<std::atomic<double>, kSignalCount> posted_scale_{};
  std::atomic<uint32_t> posted_scale_mask_{0};  // bit per Signal
};

}  // namespace rigdrive::hal
