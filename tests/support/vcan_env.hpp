// Shared helpers of the vcan tests: the interface (env RIGDRIVE_VCAN, default vcan0) must exist
// and be up; when it is not, the tests FAIL with the reason (they are never skipped).
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <memory>
#include <string>

#include "rigdrive/hal/transport/socketcan_bus.hpp"

namespace rigdrive::test {

inline std::string vcan_interface() {
  const char* v = std::getenv("RIGDRIVE_VCAN");
  return (v && *v) ? v : "vcan0";
}

inline std::unique_ptr<hal::SocketCanBus> open_vcan(std::vector<uint32_t> ids = {},
                                                    int rcvbuf = 1 << 20) {
  hal::SocketCanOptions o;
  o.interface = vcan_interface();
  o.accept_ids = std::move(ids);
  o.receive_buffer_bytes = rcvbuf;
  std::string err;
  auto bus = hal::SocketCanBus::open(o, &err);
  EXPECT_NE(bus, nullptr) << "vcan tests need a CAN interface that is up (RIGDRIVE_VCAN="
                          << o.interface << "): " << err
                          << " -- run them with scripts/vcan-vm or on a kernel with vcan";
  return bus;
}

inline int64_t ms(int64_t n) {
  return n * 1'000'000;
}

}  // namespace rigdrive::test
