// The CAN bus boundary: one frame type, one abstract bus, status codes instead of exceptions.
// Implementations: SocketCanBus (socketcan_bus.hpp, Linux CAN_RAW) and FakeBus (fake_bus.hpp,
// in-process, for unit tests). send()/receive() never allocate, throw or log.
#pragma once

#include <array>
#include <cstdint>
#include <string_view>

namespace rigdrive::hal {

// Frame flag bits (CanFrame::flags).
inline constexpr uint8_t kFrameExtended = 0x01;  // 29-bit identifier (not used by the rig protocol)
inline constexpr uint8_t kFrameRtr = 0x02;       // remote transmission request
inline constexpr uint8_t kFrameError = 0x04;     // error frame: id holds the CAN_ERR_* class bits

inline constexpr uint32_t kStdIdMask = 0x7FFu;
inline constexpr uint32_t kExtIdMask = 0x1FFFFFFFu;

struct CanFrame {
  uint32_t id = 0;  // 11-bit id, 29-bit with kFrameExtended, error class with kFrameError
  uint8_t dlc = 0;  // 0..8 (classic CAN)
  uint8_t flags = 0;
  std::array<uint8_t, 8> data{};
  // Receive time in CLOCK_MONOTONIC nanoseconds (kernel timestamp converted to the monotonic
  // clock, so it compares directly with loop deadlines); 0 when sent / unknown.
  int64_t rx_timestamp_ns = 0;
};

enum class SendResult : uint8_t {
  ok,
  would_block,  // queue full (EAGAIN/ENOBUFS): counted, frame NOT sent, caller retries next cycle
  error,        // socket/interface error (counted); see last_error()
};

enum class ReceiveResult : uint8_t {
  frame,    // a data frame was stored in the out parameter
  timeout,  // deadline reached, nothing received
  error,    // socket error (counted); see last_error()
};

enum class BusState : uint8_t {
  error_active,   // normal
  error_passive,  // controller error counters >= 128 (CAN_ERR_CRTL_*_PASSIVE)
  bus_off,        // controller switched off (CAN_ERR_BUSOFF)
  restarted,      // controller restarted after bus-off (CAN_ERR_RESTARTED); active again
};

std::string_view to_string(BusState state) noexcept;
std::string_view to_string(SendResult result) noexcept;
std::string_view to_string(ReceiveResult result) noexcept;

struct BusCounters {
  uint64_t frames_in = 0;       // data frames delivered by receive()
  uint64_t frames_out = 0;      // frames accepted by send()
  uint64_t rejected = 0;        // frames received but unusable (bad length, CAN FD, ...)
  uint64_t dropped = 0;         // frames the kernel dropped on our socket (SO_RXQ_OVFL)
  uint64_t tx_would_block = 0;  // send() calls refused because the queue was full
  uint64_t errors = 0;          // send/receive syscall errors
  uint64_t error_frames = 0;    // error frames received (they update bus_state())
};

class CanBus {
 public:
  virtual ~CanBus() = default;
  CanBus() = default;
  CanBus(const CanBus&) = delete;
  CanBus& operator=(const CanBus&) = delete;

  // Non-blocking send. Never waits for queue space.
  virtual SendResult send(const CanFrame& frame) noexcept = 0;
  // Waits until a data frame arrives or CLOCK_MONOTONIC reaches deadline_ns (absolute).
  // A deadline in the past polls once. Error frames are consumed here: they update
  // bus_state() and counters().error_frames and are not returned.
  virtual ReceiveResult receive(CanFrame& out, int64_t deadline_ns) noexcept = 0;
  virtual BusState bus_state() const noexcept = 0;
  virtual BusCounters counters() const noexcept = 0;
  // errno of the last ReceiveResult::error / SendResult::error (0 if none).
  virtual int last_error() const noexcept = 0;
};

// Pure: the bus state after an error frame (id = CAN_ERR_* class bits, data per
// linux/can/error.h). Frames without a state-relevant class leave the state unchanged.
BusState next_bus_state(BusState current, const CanFrame& error_frame) noexcept;

// CLOCK_MONOTONIC now, in nanoseconds.
int64_t monotonic_now_ns() noexcept;

}  // namespace rigdrive::hal
