#include "rigdrive/hal/transport/can_bus.hpp"

#include <linux/can/error.h>
#include <time.h>

namespace rigdrive::hal {

std::string_view to_string(BusState state) noexcept {
  switch (state) {
    case BusState::error_active:
      return "error-active";
    case BusState::error_passive:
      return "error-passive";
    case BusState::bus_off:
      return "bus-off";
    case BusState::restarted:
      return "restarted";
  }
  return "unknown";
}

std::string_view to_string(SendResult result) noexcept {
  switch (result) {
    case SendResult::ok:
      return "ok";
    case SendResult::would_block:
      return "would-block";
    case SendResult::error:
      return "error";
  }
  return "unknown";
}

std::string_view to_string(ReceiveResult result) noexcept {
  switch (result) {
    case ReceiveResult::frame:
      return "frame";
    case ReceiveResult::timeout:
      return "timeout";
    case ReceiveResult::error:
      return "error";
  }
  return "unknown";
}

BusState next_bus_state(BusState current, const CanFrame& error_frame) noexcept {
  const uint32_t cls = error_frame.id;
  // Bus-off dominates: the controller stopped. Restart means it is back (active).
  if (cls & CAN_ERR_BUSOFF) return BusState::bus_off;
  if (cls & CAN_ERR_RESTARTED) return BusState::restarted;
  if (cls & CAN_ERR_CRTL) {
    const uint8_t crtl = error_frame.data[1];
    if (crtl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) return BusState::error_passive;
    // Warning is a sub-state of error-active; the kernel reports it also on the way down.
    if (crtl & (CAN_ERR_CRTL_ACTIVE | CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) {
      return BusState::error_active;
    }
  }
  return current;
}

int64_t monotonic_now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace rigdrive::hal
