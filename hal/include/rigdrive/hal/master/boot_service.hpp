// The master's boot service: it sequences the CiA 302 boot (master/node_boot.hpp, boot_node) of
// every node while the RT loop owns the bus, on its own non-RT thread ("rd-boot"), so that whoever
// serves the status socket is never held up by a node that answers slowly or not at all.
//
//   * start(), then request_boot() of every node: the first boot, through the relay, while the
//     loop already runs (in WAIT_NODES, no torque). (boot_on_bus: a boot directly on a bus that
//     no loop owns yet.)
//   * A node that sends a boot-up (it rebooted or came back; on_boot_up, from the
//     master's events) is booted again through the master's SDO relay, as a CiA 302 master boots
//     a slave on its boot-up; a node whose boot failed and that sends nothing more is booted
//     again every retry_after_ns. One boot at a time (the relay has one lease, shared with
//     `rigdrive sdo`); the node is marked not booted in the master while it is being booted,
//     and booted again when its boot succeeds.
//   * Every node's boot posts the scales it read from the device (the signal map's device
//     units: a CiA 406 encoder's resolution, ...) to the loop before its NMT start.
//   * A drive's boot goes through LoopSide::accept_drive after its checks and writes and before
//     its NMT start: the daemon hands the drive's torque unit (0x6076 / 0x6072) to the loop there,
//     or refuses it (a limit beyond the drive's, another unit than the loop already runs with),
//     which fails that boot with the daemon's message and leaves the drive pre-operational.
//
// Thread-safe: state() and all_booted() copy under a mutex; nothing here is on the RT path.
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "rigdrive/hal/canopen/sdo_relay.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/master/node_boot.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

struct NodeBootState {
  bool booted = false;
  bool attempted = false;
  bool booting = false;   // a boot of the node is running now
  std::string message;    // the last boot's result ("drive (node 0x10): booted" or the failure)
  int sdo_transfers = 0;  // of the last boot, and its retries on timeout
  int sdo_retries = 0;
  uint16_t index = 0;  // the object that failed, its abort code (0: none)
  uint8_t sub = 0;
  uint32_t abort_code = 0;
  uint64_t boots = 0;                           // successful boots
  uint64_t failures = 0;                        // failed boots
  uint64_t retries = 0;                         // boots started by the periodic retry
  int64_t busy_from_ns = 0, busy_until_ns = 0;  // the last boot (boot-ups in it are its own)
  // The scales its last successful boot read from the device (SI per count), by Signal; 0: none.
  std::array<double, kSignalCount> device_scale{};
};

enum class BootCause : uint8_t { first, boot_up, retry };

class BootService {
 public:
  // What the service needs of the running loop: the master's relay, its booted flags, and the
  // relay's added latency (a request goes out at the end of the next cycle: two periods).
  struct LoopSide {
    SdoRelay* relay = nullptr;
    std::function<void(NodeRole, bool)> set_booted;
    int64_t relay_latency_ns = 0;
    int64_t retry_after_ns = 0;  // <= 0: only on a boot-up
    // In the drive's boot, on the service's thread, after its checks and writes and before its
    // NMT start: an error message fails the boot (the drive is not started). Empty: accepted.
    std::function<std::optional<std::string>(const BootResult&)> accept_drive;
    // Each scale a node's boot read from the device (signal map device units), before its NMT
    // start and after accept_drive: the master's post_device_scale.
    std::function<void(Signal, double)> post_device_scale;
    // After every boot on the service's thread (logging); the state is the node's new one.
    std::function<void(NodeRole, BootCause, const NodeBootState&)> on_result;
  };

  explicit BootService(const std::array<NodeBootConfig, kNodeRoleCount>& configs) : cfg_(configs) {}
  ~BootService() { stop(); }
  BootService(const BootService&) = delete;
  BootService& operator=(const BootService&) = delete;

  // A boot directly on a bus no loop owns yet (this thread; before start()). Records the result.
  BootResult boot_on_bus(CanBus& bus, NodeRole role);

  // Starts the service's thread; from now on every boot runs there, through the relay.
  void start(LoopSide side);
  // Ends the thread after the boot it is running (bounded by its SDO timeouts).
  void stop();

  // A boot-up the master received at t_ns (any thread, never blocks): queues a boot of that node
  // unless the boot-up answers the node's own running or last boot. A second boot-up within a
  // boot (the node rebooted during it) fails that boot and queues another. True when one was
  // queued.
  bool on_boot_up(NodeRole role, int64_t t_ns);
  // Queues a boot (the first boot of each node after start(); an operator's request).
  void request_boot(NodeRole role);

  // The boot's configuration of a node (what it checks: identity and where it comes from).
  [[nodiscard]] const NodeBootConfig& config(NodeRole role) const { return cfg_[index(role)]; }
  [[nodiscard]] NodeBootState state(NodeRole role) const;
  [[nodiscard]] std::array<NodeBootState, kNodeRoleCount> states() const;
  // Every one of roles booted (default: the fixed layout's three).
  [[nodiscard]] bool all_booted(NodeSet roles = {}) const;
  // The drive's torque unit of its last successful boot.
  [[nodiscard]] BootResult last_drive_boot() const;

 private:
  void record(NodeRole role, const BootResult& r, int64_t from_ns);  // mutex held
  void run();
  // The role to boot now (a queued one, else a due retry), or -1; *wait_ns: how long until the
  // next retry is due. Mutex held.
  int next_role(int64_t now_ns, int64_t* wait_ns, BootCause* cause);
  BootResult boot_through_relay(NodeRole role);

  const std::array<NodeBootConfig, kNodeRoleCount> cfg_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::array<NodeBootState, kNodeRoleCount> state_{};
  std::array<bool, kNodeRoleCount> queued_{};
  // Boot-ups of the node seen within its current or last boot (the first is its own).
  std::array<int, kNodeRoleCount> boot_ups_in_boot_{};
  BootResult drive_boot_{};
  LoopSide side_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace rigdrive::hal
