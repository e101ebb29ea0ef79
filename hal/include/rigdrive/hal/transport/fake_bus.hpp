// In-process CAN bus for unit tests: several endpoints on one shared medium, each endpoint a
// CanBus. A frame sent by one endpoint is delivered to every other endpoint (like a real bus,
// own frames are not echoed). Faults are injectable: loss, delay, corruption, error frames.
//
// Time: delivery times use a clock the test controls (manual) or CLOCK_MONOTONIC (real).
// With the manual clock, receive() never sleeps: it returns a frame due at or before the
// deadline (advancing the clock to the frame's time), else advances the clock to the deadline and
// returns timeout. Single-threaded use only (no locks: tests drive every endpoint from one thread).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

class FakeBus;

struct FakeBusFaults {
  double loss_probability = 0.0;     // each delivery dropped with this probability
  double corrupt_probability = 0.0;  // each delivery gets one random data bit flipped
  int64_t delay_ns = 0;              // added delivery delay
  uint32_t only_id = 0xFFFFFFFFu;    // apply loss/corruption only to this id (all if ~0)
};

class FakeEndpoint final : public CanBus {
 public:
  SendResult send(const CanFrame& frame) noexcept override;
  ReceiveResult receive(CanFrame& out, int64_t deadline_ns) noexcept override;
  BusState bus_state() const noexcept override { return state_; }
  BusCounters counters() const noexcept override { return counters_; }
  int last_error() const noexcept override { return 0; }

  // Accept only these ids (empty = all), like CAN_RAW_FILTER.
  void set_filter(std::vector<uint32_t> ids) { filter_ = std::move(ids); }
  // Receive queue capacity (preallocated ring; default 4096); frames beyond it are dropped and
  // counted (like SO_RXQ_OVFL). Clears the queue. Not for the real-time path.
  void set_queue_capacity(std::size_t frames);
  // Make send() report would_block (counted) for the next n calls.
  void refuse_sends(int n) noexcept { refuse_sends_ = n; }
  std::size_t pending() const noexcept { return count_; }

 private:
  friend class FakeBus;
  explicit FakeEndpoint(FakeBus* bus);
  void deliver(const CanFrame& frame, int64_t due_ns) noexcept;
  bool accepts(const CanFrame& frame) const noexcept;

  FakeBus* bus_;
  std::vector<uint32_t> filter_;
  struct Pending {
    CanFrame frame;
    int64_t due_ns;
  };
  std::vector<Pending> ring_;  // FIFO; every delivery has the same delay, so due times ascend
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  int refuse_sends_ = 0;
  BusState state_ = BusState::error_active;
  BusCounters counters_{};
};

class FakeBus {
 public:
  enum class Clock { manual, real };
  explicit FakeBus(Clock clock = Clock::manual, uint64_t seed = 1);
  FakeBus(const FakeBus&) = delete;
  FakeBus& operator=(const FakeBus&) = delete;

  // Endpoints live as long as the FakeBus.
  FakeEndpoint& add_endpoint();
  void set_faults(const FakeBusFaults& faults) noexcept { faults_ = faults; }
  // Deliver an error frame (CAN_ERR_* class in id, data as linux/can/error.h) to all endpoints.
  void inject_error_frame(uint32_t err_class, const std::array<uint8_t, 8>& data) noexcept;

  int64_t now_ns() const noexcept;
  void set_now_ns(int64_t t) noexcept { manual_now_ns_ = t; }
  void advance_ns(int64_t dt) noexcept { manual_now_ns_ += dt; }
  Clock clock() const noexcept { return clock_; }
  uint64_t frames_on_wire() const noexcept { return frames_on_wire_; }

 private:
  friend class FakeEndpoint;
  void broadcast(const FakeEndpoint* from, const CanFrame& frame) noexcept;
  double uniform() noexcept;

  Clock clock_;
  int64_t manual_now_ns_ = 0;
  uint64_t rng_state_;
  FakeBusFaults faults_{};
  uint64_t frames_on_wire_ = 0;
  std::vector<std::unique_ptr<FakeEndpoint>> endpoints_;
};

}  // namespace rigdrive::hal
