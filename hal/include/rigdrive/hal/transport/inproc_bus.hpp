// A two-ended CAN bus inside one process, for two threads at once: what one end sends, the other
// end receives (own frames are not echoed, like a real bus). Used by rigdrived --bus sim: the
// daemon's RT thread owns the master end, the simulator thread the nodes end.
//
// Each direction is a fixed-size single-producer/single-consumer ring (allocated in the
// constructor); send() and receive() never allocate, lock, throw or log. A receiver that has to
// wait sleeps on a futex with an absolute CLOCK_MONOTONIC deadline; a sender wakes it (a system
// call only when a receiver is waiting).
//
// Lock-step (Options::lockstep): receive() on the master end reports a timeout only once the
// nodes end has taken every frame the master sent and come back to receive() with nothing left
// (so its answers are already queued), or the nodes end is closed, or lockstep_timeout_ns passed
// after the deadline. A SYNC is therefore always answered within its own cycle however slow the
// simulator thread is: the run is deterministic. The receive deadline of the nodes end is never
// extended.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>

#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

class InProcessBus;

class InProcessEnd final : public CanBus {
 public:
  SendResult send(const CanFrame& frame) noexcept override;
  ReceiveResult receive(CanFrame& out, int64_t deadline_ns) noexcept override;
  BusState bus_state() const noexcept override { return BusState::error_active; }
  BusCounters counters() const noexcept override;
  int last_error() const noexcept override { return 0; }

  // This end stops taking part: the peer's lock-step waits end, frames sent to it are dropped.
  void close() noexcept;
  [[nodiscard]] bool closed() const noexcept { return closed_.load(std::memory_order_acquire); }
  // Frames waiting to be received at this end.
  [[nodiscard]] std::size_t pending() const noexcept;
  // Frames with these ids (at most kMaxLazyIds) are queued at this end without waking its
  // receiver: it takes them, in order, at its next wake-up (another frame, its deadline), as a
  // CAN controller that raises no interrupt for them would. A lock-step master that waits for
  // this end to catch up wakes it itself. Set before either thread uses the bus.
  static constexpr std::size_t kMaxLazyIds = 8;
  void set_lazy_ids(std::initializer_list<uint32_t> ids) noexcept;

 private:
  friend class InProcessBus;
  InProcessEnd(std::size_t capacity, bool lockstep_master, int64_t lockstep_timeout_ns);
  bool pop(CanFrame& out) noexcept;
  bool push(const CanFrame& f) noexcept;  // called by the peer's thread
  void wake() noexcept;                   // called by the peer's thread
  void wait(uint32_t seen, int64_t until_ns) noexcept;
  [[nodiscard]] bool peer_quiescent() const noexcept;

  InProcessEnd* peer_ = nullptr;
  std::unique_ptr<CanFrame[]> ring_;
  std::size_t mask_;
  // Ring indices: tail_ written by the peer (producer), head_ by this end (consumer).
  alignas(64) std::atomic<uint64_t> tail_{0};
  alignas(64) std::atomic<uint64_t> head_{0};
  alignas(64) std::atomic<uint32_t> wake_seq_{0};  // futex word: bumped on every push / idle
  std::atomic<uint32_t> waiters_{0};  // threads in (or entering) the futex wait on wake_seq_
  // Lock-step: frames this end pushed into the peer, and the number of frames this end had
  // taken when it last found its queue empty (both read by the peer).
  std::atomic<uint64_t> sent_{0};
  std::atomic<uint64_t> idle_at_{0};
  std::atomic<bool> closed_{false};
  std::array<uint32_t, kMaxLazyIds> lazy_ids_{};
  std::size_t lazy_count_ = 0;
  [[nodiscard]] bool lazy(uint32_t id) const noexcept;
  bool lockstep_master_;
  int64_t lockstep_timeout_ns_;
  // Counters (relaxed atomics: any thread may read them). dropped_ is written by the peer.
  std::atomic<uint64_t> frames_in_{0};
  std::atomic<uint64_t> frames_out_{0};
  std::atomic<uint64_t> dropped_{0};
};

class InProcessBus {
 public:
  struct Options {
    std::size_t capacity = 1024;  // frames per direction (rounded up to a power of two)
    bool lockstep = false;
    int64_t lockstep_timeout_ns = 1'000'000'000;  // a nodes end stuck this long is given up
  };
  InProcessBus();
  explicit InProcessBus(const Options& options);
  InProcessBus(const InProcessBus&) = delete;
  InProcessBus& operator=(const InProcessBus&) = delete;

  InProcessEnd& master() noexcept { return *master_; }
  InProcessEnd& nodes() noexcept { return *nodes_; }
  [[nodiscard]] const Options& options() const noexcept { return options_; }

 private:
  Options options_;
  std::unique_ptr<InProcessEnd> master_;
  std::unique_ptr<InProcessEnd> nodes_;
};

}  // namespace rigdrive::hal
