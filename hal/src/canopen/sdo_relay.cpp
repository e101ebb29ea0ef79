#include "rigdrive/hal/canopen/sdo_relay.hpp"

#include <time.h>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"

namespace rigdrive::hal {

namespace {
constexpr bool is_standard_data(const CanFrame& f) noexcept {
  return (f.flags & (kFrameExtended | kFrameRtr)) == 0;
}
void sleep_200us() noexcept {
  timespec ts{0, 200'000};
  ::nanosleep(&ts, nullptr);
}
}  // namespace

bool SdoRelay::acquire() noexcept {
  bool expected = false;
  return leased_.compare_exchange_strong(expected, true, std::memory_order_acq_rel);
}

void SdoRelay::release() noexcept {
  response_cob_.store(0, std::memory_order_release);
  copy_cob_.store(0, std::memory_order_release);
  drain();
  leased_.store(false, std::memory_order_release);
}

bool SdoRelay::post(const CanFrame& request, uint32_t response_cob) noexcept {
  response_cob_.store(response_cob, std::memory_order_release);
  return requests_.try_push(request);
}

void SdoRelay::drain() noexcept {
  while (responses_.try_pop()) {
  }
}

bool SdoRelay::take(const CanFrame& f) noexcept {
  if (!is_standard_data(f)) return false;
  const uint32_t answer = response_cob_.load(std::memory_order_acquire);
  if (answer != 0 && f.id == answer) {
    if (!responses_.try_push(f)) dropped_.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  const uint32_t copied = copy_cob_.load(std::memory_order_acquire);
  if (copied != 0 && f.id == copied && !responses_.try_push(f))
    dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

std::optional<CanFrame> SdoRelay::next_request(bool allowed) noexcept {
  const auto request = requests_.try_pop();
  if (!request) return std::nullopt;
  if (!allowed) {
    refused_.fetch_add(1, std::memory_order_release);
    return std::nullopt;
  }
  sent_.fetch_add(1, std::memory_order_release);
  return request;
}

SdoRelayBus::SdoRelayBus(SdoRelay& relay, uint8_t node, int64_t lease_until_ns) noexcept
    : relay_(relay), node_(node) {
  while (!(leased_ = relay_.acquire()) && monotonic_now_ns() < lease_until_ns) sleep_200us();
  if (!leased_) return;
  refused_before_ = relay_.refused();
  relay_.drain();
  relay_.copy(cob_heartbeat(node_));
}

SdoRelayBus::~SdoRelayBus() {
  if (leased_) relay_.release();
}

SendResult SdoRelayBus::send(const CanFrame& frame) noexcept {
  if (relay_.closed()) {
    ++counters_.errors;
    return SendResult::error;
  }
  if (!leased_ || !relay_.post(frame, cob_sdo_tx(node_))) {
    ++counters_.tx_would_block;
    return SendResult::would_block;
  }
  ++counters_.frames_out;
  return SendResult::ok;
}

ReceiveResult SdoRelayBus::receive(CanFrame& out, int64_t deadline_ns) noexcept {
  while (true) {
    if (leased_) {
      if (const auto f = relay_.pop_response()) {
        out = *f;
        ++counters_.frames_in;
        return ReceiveResult::frame;
      }
    }
    // A refused frame: nothing will come; the caller's deadline ends it.
    if (relay_.closed() || monotonic_now_ns() >= deadline_ns) return ReceiveResult::timeout;
    sleep_200us();
  }
}

}  // namespace rigdrive::hal
