// The CANopen boot of the nodes while rigdrived runs (bus.canopen.boot; issue 12 "Bad input and
// safety"): a node whose boot fails (an abort, no answer, a wrong identity) does not stop the
// daemon; it stays not booted (the loop stays in WAIT_NODES, no NMT start, no torque) with the
// failure in status, and a node that sends a boot-up (it rebooted, or it came back) is booted
// again through the running loop's SDO relay, as a CiA 302 master boots a slave on its boot-up.
// Non-RT: the main thread; a boot blocks it for the boot's SDO transfers (each at most two
// request timeouts).
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/hal/can_bus.hpp"
#include "rigdrive/hal/master.hpp"

namespace rigdrive::daemon {

// A hal::CanBus over the loop's SDO relay for one node: send() queues a frame for the RT thread
// (sent at the end of its next cycle, never while RUNNING/STOPPING), receive() returns the node's
// SDO answers and copies of its heartbeats. So hal::boot_node runs unchanged through the loop.
class RelayBus final : public hal::CanBus {
 public:
  RelayBus(RtLoop& loop, uint8_t node);
  ~RelayBus() override { loop_.end_sdo(); }
  hal::SendResult send(const hal::CanFrame& frame) noexcept override;
  hal::ReceiveResult receive(hal::CanFrame& out, int64_t deadline_ns) noexcept override;
  hal::BusState bus_state() const noexcept override { return hal::BusState::error_active; }
  hal::BusCounters counters() const noexcept override { return counters_; }
  int last_error() const noexcept override { return 0; }
  // The loop refused a frame (it is RUNNING or STOPPING).
  [[nodiscard]] bool refused() const noexcept { return loop_.sdo_refused() != refused_before_; }

 private:
  RtLoop& loop_;
  uint8_t node_;
  uint64_t refused_before_;
  hal::BusCounters counters_{};
};

struct NodeBootState {
  bool booted = false;
  bool attempted = false;
  std::string message;  // the last boot's result ("drive (node 0x10): booted" or the failure)
  uint16_t index = 0;   // the object that failed, its abort code (0: none)
  uint8_t sub = 0;
  uint32_t abort_code = 0;
  uint64_t boots = 0;                           // successful boots
  uint64_t failures = 0;                        // failed boots
  uint64_t retries = 0;                         // boots started by the periodic retry
  int64_t busy_from_ns = 0, busy_until_ns = 0;  // the last boot (boot-ups in it are its own)
};

class CanopenNodes {
 public:
  explicit CanopenNodes(const std::array<hal::NodeBootConfig, kNodeCount>& configs)
      : cfg_(configs) {}

  // The first boot, before the loop runs, directly on the bus. Records the result.
  hal::BootResult boot_on_bus(hal::CanBus& bus, hal::NodeRole role);
  // A boot through the running loop's relay (reset communication, then the whole sequence).
  // Marks the node not booted in the loop first, booted again when it succeeds.
  hal::BootResult boot_through_loop(RtLoop& loop, hal::NodeRole role);
  // The loop's torque unit (fixed when it was built): a re-boot of the drive that reads another
  // 0x6076 / 0x6072 fails ("restart rigdrived"). 0 = not checked.
  void expect_drive_torque(uint32_t rated_mnm, uint16_t max_permille) {
    expected_rated_mnm_ = rated_mnm;
    expected_max_permille_ = max_permille;
  }
  // Tells the loop which nodes are booted (before run()).
  void apply_to(RtLoop& loop) const;
  // A loop event: a boot-up of a node (not one its own boot caused) boots it again. True when a
  // boot ran.
  bool on_event(RtLoop& loop, const LoopEvent& e);
  // The periodic retry: the first node whose last boot failed at least retry_after_ns before
  // now_ns is booted again (one per call, so the caller keeps serving its socket between boots).
  // The node booted, or nullopt when none was due (retry_after_ns <= 0: never).
  std::optional<hal::NodeRole> retry_failed(RtLoop& loop, int64_t now_ns, int64_t retry_after_ns);

  [[nodiscard]] const NodeBootState& state(hal::NodeRole role) const {
    return state_[hal::index(role)];
  }
  [[nodiscard]] bool all_booted() const;
  // status "canopen": per node booted, boots, failures, message, object, abort code.
  [[nodiscard]] nlohmann::json to_json() const;
  // The drive's torque unit of its last successful boot.
  [[nodiscard]] const hal::BootResult& last_drive_boot() const { return drive_boot_; }

 private:
  void record(hal::NodeRole role, const hal::BootResult& r, int64_t from_ns);
  std::array<hal::NodeBootConfig, kNodeCount> cfg_;
  std::array<NodeBootState, kNodeCount> state_{};
  hal::BootResult drive_boot_{};
  uint32_t expected_rated_mnm_ = 0;
  uint16_t expected_max_permille_ = 0;
};

}  // namespace rigdrive::daemon
