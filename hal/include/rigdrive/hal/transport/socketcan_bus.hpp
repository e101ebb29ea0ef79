// Linux SocketCAN (CAN_RAW) implementation of CanBus.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

struct SocketCanOptions {
  std::string interface = "vcan0";
  // Kernel CAN_RAW_FILTER: exact 11-bit ids to accept. Empty = accept every frame.
  std::vector<uint32_t> accept_ids;
  bool error_frames = true;            // CAN_RAW_ERR_FILTER = CAN_ERR_MASK, mapped to bus_state()
  bool receive_own = false;            // CAN_RAW_RECV_OWN_MSGS
  int receive_buffer_bytes = 1 << 20;  // SO_RCVBUF(FORCE) request; the kernel may cap it
};

// Kernel receive stamps (SO_TIMESTAMPNS) are CLOCK_REALTIME; the loop compares them with
// CLOCK_MONOTONIC deadlines, so each is shifted by the offset REALTIME − MONOTONIC measured when
// the frame is read. A step of the realtime clock (date -s, an NTP step) between a frame's arrival
// and its read would move that frame's converted stamp by the whole step (an hour forward makes a
// fresh PDO look an hour old: dropped as stale). The converter remembers the offset before the
// last step and uses it for a frame whose stamp only makes sense with it: a converted stamp later
// than now, or earlier than a frame already read (a socket queue is in arrival order). Pure.
class RxStampConverter {
 public:
  // An offset change beyond this is a step. NTP steps only beyond 128 ms (it slews below), and
  // under emulation the offset measurement itself jitters by milliseconds: smaller changes are
  // followed, not treated as steps.
  static constexpr int64_t kStepNs = 50'000'000;
  static constexpr int64_t kSlackNs = 1'000'000;  // stamp order / offset measurement tolerance
  // stamp_real_ns: the kernel stamp; offset_ns: REALTIME − MONOTONIC now; mono_now_ns: now.
  int64_t to_monotonic(int64_t stamp_real_ns, int64_t offset_ns, int64_t mono_now_ns) noexcept;
  [[nodiscard]] uint64_t steps() const noexcept { return steps_; }  // realtime steps seen

 private:
  bool have_ = false, have_prev_ = false;
  int64_t offset_ = 0, prev_offset_ = 0;
  int64_t last_ = 0;  // latest converted stamp (valid once have_)
  uint64_t steps_ = 0;
};

class SocketCanBus final : public CanBus {
 public:
  // Opens and binds the socket. On failure returns nullptr and sets *error to a message naming
  // the interface and the errno text (e.g. "vcan0: socket(AF_CAN): Address family not supported
  // by protocol (kernel has no CAN support)").
  static std::unique_ptr<SocketCanBus> open(const SocketCanOptions& options, std::string* error);
  ~SocketCanBus() override;

  SendResult send(const CanFrame& frame) noexcept override;
  ReceiveResult receive(CanFrame& out, int64_t deadline_ns) noexcept override;
  BusState bus_state() const noexcept override { return state_; }
  BusCounters counters() const noexcept override { return counters_; }
  int last_error() const noexcept override { return last_errno_; }

  int fd() const noexcept { return fd_; }
  const std::string& interface() const noexcept { return interface_; }
  int effective_receive_buffer_bytes() const noexcept { return rcvbuf_bytes_; }
  // CLOCK_REALTIME steps seen while converting receive stamps (RxStampConverter).
  uint64_t realtime_steps() const noexcept { return stamps_.steps(); }

 private:
  SocketCanBus(int fd, std::string interface, int rcvbuf_bytes);
  // One non-blocking recvmsg. Returns 1 frame stored, 0 nothing (EAGAIN), -1 error.
  int read_one(CanFrame& out) noexcept;

  int fd_ = -1;
  std::string interface_;
  int rcvbuf_bytes_ = 0;
  BusState state_ = BusState::error_active;
  BusCounters counters_{};
  int last_errno_ = 0;
  RxStampConverter stamps_;
};

// Human text for an errno from socket(AF_CAN)/bind/ioctl, with a hint for common causes.
std::string describe_can_errno(int err);

}  // namespace rigdrive::hal
