// Opening SocketCAN with bad input fails with a message naming the interface and the cause,
// whether or not the kernel has CAN (host: EAFNOSUPPORT; vcan guest: ENODEV).
#include <gtest/gtest.h>

#include "rigdrive/hal/transport/socketcan_bus.hpp"

namespace rigdrive::hal {
namespace {

SocketCanOptions iface(const std::string& name) {
  SocketCanOptions o;
  o.interface = name;
  return o;
}

TEST(SocketCanOpen, UnknownInterfaceIsAClearError) {
  std::string err;
  auto bus = SocketCanBus::open(iface("nosuchcan7"), &err);
  EXPECT_EQ(bus, nullptr);
  EXPECT_NE(err.find("nosuchcan7"), std::string::npos) << err;
  const bool no_can = err.find("kernel has no CAN") != std::string::npos;
  const bool no_dev = err.find("No such device") != std::string::npos;
  EXPECT_TRUE(no_can || no_dev) << err;
}

TEST(SocketCanOpen, BadInterfaceNamesAreRejectedBeforeAnySyscall) {
  std::string err;
  EXPECT_EQ(SocketCanBus::open(iface(""), &err), nullptr);
  EXPECT_NE(err.find("invalid CAN interface name"), std::string::npos) << err;
  EXPECT_EQ(SocketCanBus::open(iface("a-very-long-interface-name"), &err), nullptr);
  EXPECT_NE(err.find("a-very-long-interface-name"), std::string::npos) << err;
}

TEST(SocketCanOpen, ErrnoDescriptionsCarryHints) {
  EXPECT_NE(describe_can_errno(EAFNOSUPPORT).find("kernel has no CAN"), std::string::npos);
  EXPECT_NE(describe_can_errno(ENODEV).find("ip link add"), std::string::npos);
}

}  // namespace
}  // namespace rigdrive::hal
