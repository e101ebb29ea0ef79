// The master's SDO channel (CiA 301 SDO on a bus the RT thread owns). The boot of a node and
// commissioning transfers run on non-RT threads; their frames cross to the RT thread here and
// go out in the loop's own non-RT phase (Master::relay_sdo, never while the loop controls the
// drive), and the node's answers are taken off the bus before decoding and handed back.
//
// One transfer at a time: a client holds the lease (acquire/release) for the whole of its
// transfer or boot, so the boot service and `rigdrive sdo` never interleave their frames in the
// single-producer rings. Lock-free on the RT side; nothing here allocates or blocks.
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>

#include "rigdrive/hal/transport/can_bus.hpp"
#include "rigdrive/hal/transport/spsc_ring.hpp"

namespace rigdrive::hal {

class SdoRelay {
 public:
  // ---- the client (non-RT; the holder of the lease only, except acquire) ----
  // True when the caller now holds the lease; false while another client holds it.
  [[nodiscard]] bool acquire() noexcept;
  // Ends the transfer: no more answers are handed back, leftovers are dropped, the lease is free.
  void release() noexcept;
  [[nodiscard]] bool leased() const noexcept { return leased_.load(std::memory_order_acquire); }
  // Queues a request for the RT thread; from now on frames with id response_cob come back.
  // False when the queue is full (the transfer's timeout sends it again).
  bool post(const CanFrame& request, uint32_t response_cob) noexcept;
  [[nodiscard]] std::optional<CanFrame> pop_response() noexcept { return responses_.try_pop(); }
  // Frames with this id are handed back as well as decoded (a boot watches the node's boot-up
  // and heartbeat). 0 = none; release() clears it.
  void copy(uint32_t cob) noexcept { copy_cob_.store(cob, std::memory_order_release); }
  // Drops answers left from an earlier transfer.
  void drain() noexcept;

  // The loop is gone (any thread): relayed sends fail and receives end at once, so a boot or a
  // transfer that still runs ends in its first step instead of its timeouts.
  void close() noexcept { closed_.store(true, std::memory_order_release); }
  [[nodiscard]] bool closed() const noexcept { return closed_.load(std::memory_order_acquire); }

  // ---- the RT side (Master) ----
  // A received frame: true when it is the transfer's answer (taken, not decoded). A copied id is
  // handed back and still decoded (false).
  bool take(const CanFrame& f) noexcept;
  // The next queued request, or nullopt. With allowed false the request is dropped and counted
  // as refused (the client sees refused() change and gives up).
  [[nodiscard]] std::optional<CanFrame> next_request(bool allowed) noexcept;

  // ---- counters (any thread) ----
  [[nodiscard]] uint64_t sent() const noexcept { return sent_.load(std::memory_order_acquire); }
  [[nodiscard]] uint64_t refused() const noexcept {
    return refused_.load(std::memory_order_acquire);
  }
  // Answers lost to a full ring (the transfer times out and retries once).
  [[nodiscard]] uint64_t dropped() const noexcept {
    return dropped_.load(std::memory_order_acquire);
  }

 private:
  SpscRing<CanFrame, 4> requests_;
  SpscRing<CanFrame, 16> responses_;
  std::atomic<bool> leased_{false};
  std::atomic<bool> closed_{false};
  std::atomic<uint32_t> response_cob_{0};  // 0 = no transfer: nothing handed back
  std::atomic<uint32_t> copy_cob_{0};
  std::atomic<uint64_t> sent_{0};
  std::atomic<uint64_t> refused_{0};
  std::atomic<uint64_t> dropped_{0};
};

// A CanBus over the relay for one node, so that hal::boot_node (master/node_boot.hpp) runs
// unchanged from a non-RT thread while the loop owns the bus. It takes the relay's lease, waiting
// until lease_until_ns for another transfer to end; leased() says whether it got it (without the
// lease every send would-blocks and the boot times out). receive() returns the node's SDO answers
// and copies of its heartbeats and boot-up.
class SdoRelayBus final : public CanBus {
 public:
  SdoRelayBus(SdoRelay& relay, uint8_t node, int64_t lease_until_ns) noexcept;
  ~SdoRelayBus() override;
  SdoRelayBus(const SdoRelayBus&) = delete;
  SdoRelayBus& operator=(const SdoRelayBus&) = delete;

  [[nodiscard]] bool leased() const noexcept { return leased_; }
  // The loop refused a request (it is RUNNING or STOPPING).
  [[nodiscard]] bool refused() const noexcept { return relay_.refused() != refused_before_; }

  SendResult send(const CanFrame& frame) noexcept override;
  ReceiveResult receive(CanFrame& out, int64_t deadline_ns) noexcept override;
  BusState bus_state() const noexcept override { return BusState::error_active; }
  BusCounters counters() const noexcept override { return counters_; }
  int last_error() const noexcept override { return 0; }

 private:
  SdoRelay& relay_;
  uint8_t node_;
  bool leased_ = false;
  uint64_t refused_before_ = 0;
  BusCounters counters_{};
};

}  // namespace rigdrive::hal
