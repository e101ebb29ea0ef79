#include "rigdrive/hal/transport/fake_bus.hpp"

#include <time.h>

#include <algorithm>

namespace rigdrive::hal {

namespace {
constexpr std::size_t kDefaultCapacity = 4096;
}

FakeEndpoint::FakeEndpoint(FakeBus* bus) : bus_(bus), ring_(kDefaultCapacity) {}

void FakeEndpoint::set_queue_capacity(std::size_t frames) {
  ring_.assign(std::max<std::size_t>(frames, 1), Pending{});
  head_ = 0;
  count_ = 0;
}

bool FakeEndpoint::accepts(const CanFrame& frame) const noexcept {
  if (frame.flags & kFrameError) return true;  // error frames are always wanted (CAN_ERR_MASK)
  if (filter_.empty()) return true;
  return std::find(filter_.begin(), filter_.end(), frame.id) != filter_.end();
}

void FakeEndpoint::deliver(const CanFrame& frame, int64_t due_ns) noexcept {
  if (!accepts(frame)) return;
  if (count_ == ring_.size()) {
    ++counters_.dropped;  // like SO_RXQ_OVFL: the receiver was too slow
    return;
  }
  ring_[(head_ + count_) % ring_.size()] = Pending{frame, due_ns};
  ++count_;
}

SendResult FakeEndpoint::send(const CanFrame& frame) noexcept {
  if (refuse_sends_ > 0) {
    --refuse_sends_;
    ++counters_.tx_would_block;
    return SendResult::would_block;
  }
  if (frame.dlc > 8) {
    ++counters_.errors;
    return SendResult::error;
  }
  ++counters_.frames_out;
  bus_->broadcast(this, frame);
  return SendResult::ok;
}

ReceiveResult FakeEndpoint::receive(CanFrame& out, int64_t deadline_ns) noexcept {
  for (;;) {
    const int64_t now = bus_->now_ns();
    if (count_ > 0) {
      Pending& p = ring_[head_];
      const int64_t due = p.due_ns;
      if (due <= std::max(now, deadline_ns)) {
        if (due > now) {
          if (bus_->clock() == FakeBus::Clock::manual) {
            bus_->set_now_ns(due);
          } else {
            const timespec ts{static_cast<time_t>(due / 1'000'000'000),
                              static_cast<long>(due % 1'000'000'000)};
            clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
          }
        }
        CanFrame f = p.frame;
        f.rx_timestamp_ns = std::max(due, bus_->now_ns());
        head_ = (head_ + 1) % ring_.size();
        --count_;
        if (f.flags & kFrameError) {
          ++counters_.error_frames;
          state_ = next_bus_state(state_, f);
          continue;
        }
        ++counters_.frames_in;
        out = f;
        return ReceiveResult::frame;
      }
    }
    // Nothing due before the deadline.
    if (deadline_ns > now) {
      if (bus_->clock() == FakeBus::Clock::manual) {
        bus_->set_now_ns(deadline_ns);
      } else {
        const timespec ts{static_cast<time_t>(deadline_ns / 1'000'000'000),
                          static_cast<long>(deadline_ns % 1'000'000'000)};
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      }
    }
    return ReceiveResult::timeout;
  }
}

FakeBus::FakeBus(Clock clock, uint64_t seed) : clock_(clock), rng_state_(seed ? seed : 1) {
  endpoints_.reserve(16);
}

FakeEndpoint& FakeBus::add_endpoint() {
  endpoints_.push_back(std::unique_ptr<FakeEndpoint>(new FakeEndpoint(this)));
  return *endpoints_.back();
}

int64_t FakeBus::now_ns() const noexcept {
  return clock_ == Clock::manual ? manual_now_ns_ : monotonic_now_ns();
}

double FakeBus::uniform() noexcept {
  // xorshift64*: deterministic per seed, no allocation.
  rng_state_ ^= rng_state_ >> 12;
  rng_state_ ^= rng_state_ << 25;
  rng_state_ ^= rng_state_ >> 27;
  const uint64_t r = rng_state_ * 2685821657736338717ULL;
  return static_cast<double>(r >> 11) * (1.0 / 9007199254740992.0);
}

void FakeBus::broadcast(const FakeEndpoint* from, const CanFrame& frame) noexcept {
  ++frames_on_wire_;
  const int64_t due = now_ns() + faults_.delay_ns;
  const bool targeted = faults_.only_id == 0xFFFFFFFFu || faults_.only_id == frame.id;
  for (auto& ep : endpoints_) {
    if (ep.get() == from) continue;
    if (targeted && faults_.loss_probability > 0 && uniform() < faults_.loss_probability) continue;
    CanFrame f = frame;
    if (targeted && faults_.corrupt_probability > 0 && uniform() < faults_.corrupt_probability) {
      if (f.dlc == 0) {
        f.dlc = 1;  // a corrupted empty frame grows a byte
      } else {
        const auto bit = static_cast<unsigned>(uniform() * 8.0 * f.dlc);
        f.data[bit / 8] = static_cast<uint8_t>(f.data[bit / 8] ^ (1u << (bit % 8)));
      }
    }
    ep->deliver(f, due);
  }
}

void FakeBus::inject_error_frame(uint32_t err_class, const std::array<uint8_t, 8>& data) noexcept {
  CanFrame f;
  f.id = err_class;
  f.dlc = 8;
  f.flags = kFrameError;
  f.data = data;
  const int64_t due = now_ns();
  for (auto& ep : endpoints_) ep->deliver(f, due);
}

}  // namespace rigdrive::hal
