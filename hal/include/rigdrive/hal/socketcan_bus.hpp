// Linux SocketCAN (CAN_RAW) implementation of CanBus.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rigdrive/hal/can_bus.hpp"

namespace rigdrive::hal {

struct SocketCanOptions {
  std::string interface = "vcan0";
  // Kernel CAN_RAW_FILTER: exact 11-bit ids to accept. Empty = accept every frame.
  std::vector<uint32_t> accept_ids;
  bool error_frames = true;            // CAN_RAW_ERR_FILTER = CAN_ERR_MASK, mapped to bus_state()
  bool receive_own = false;            // CAN_RAW_RECV_OWN_MSGS
  int receive_buffer_bytes = 1 << 20;  // SO_RCVBUF(FORCE) request; the kernel may cap it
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
};

// Human text for an errno from socket(AF_CAN)/bind/ioctl, with a hint for common causes.
std::string describe_can_errno(int err);

}  // namespace rigdrive::hal
