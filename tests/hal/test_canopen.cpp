// Node-side NMT: boot-up into pre-operational, start/stop/pre-op/resets, "all nodes", PDO gating.
#include <gtest/gtest.h>

#include "rigdrive/hal/canopen/nmt.hpp"

namespace rigdrive::hal {
namespace {

TEST(Nmt, NothingBeforeBootThenPreOperational) {
  NmtNode n(0x20);
  EXPECT_FALSE(n.heartbeat_allowed());
  EXPECT_FALSE(n.pdo_allowed());
  EXPECT_FALSE(n.on_command(NmtCommand::start, 0x20).applies);  // not booted: ignores NMT
  EXPECT_TRUE(n.boot());
  EXPECT_EQ(n.state(), NmtState::pre_operational);
  EXPECT_TRUE(n.heartbeat_allowed());
  EXPECT_TRUE(n.emcy_allowed());
  EXPECT_FALSE(n.pdo_allowed());
}

TEST(Nmt, EveryCommandFromEveryState) {
  struct Row {
    NmtCommand cmd;
    NmtState after;
    bool boot_up;
  };
  const Row rows[] = {{NmtCommand::start, NmtState::operational, false},
                      {NmtCommand::stop, NmtState::stopped, false},
                      {NmtCommand::enter_pre_operational, NmtState::pre_operational, false},
                      {NmtCommand::reset_node, NmtState::pre_operational, true},
                      {NmtCommand::reset_communication, NmtState::pre_operational, true}};
  for (NmtCommand into : {NmtCommand::start, NmtCommand::stop, NmtCommand::enter_pre_operational}) {
    for (const Row& r : rows) {
      NmtNode n(0x10);
      n.boot();
      n.on_command(into, 0x10);
      const auto e = n.on_command(r.cmd, 0x10);
      EXPECT_TRUE(e.applies);
      EXPECT_EQ(e.send_boot_up, r.boot_up);
      EXPECT_EQ(n.state(), r.after) << to_string(into) << " then " << to_string(r.cmd);
    }
  }
}

TEST(Nmt, AllNodesAndOtherNodes) {
  NmtNode a(0x10), b(0x20);
  a.boot();
  b.boot();
  for (NmtNode* n : {&a, &b}) EXPECT_TRUE(n->on_command(NmtCommand::start, kNmtAllNodes).applies);
  EXPECT_EQ(a.state(), NmtState::operational);
  EXPECT_EQ(b.state(), NmtState::operational);
  EXPECT_FALSE(a.on_command(NmtCommand::stop, 0x20).applies);
  EXPECT_TRUE(b.on_command(NmtCommand::stop, 0x20).applies);
  EXPECT_EQ(a.state(), NmtState::operational);
  EXPECT_EQ(b.state(), NmtState::stopped);
}

TEST(Nmt, PdosOnlyInOperationalEmcyNotInStopped) {
  NmtNode n(0x30);
  n.boot();
  n.on_command(NmtCommand::start, 0);
  EXPECT_TRUE(n.pdo_allowed());
  EXPECT_TRUE(n.emcy_allowed());
  n.on_command(NmtCommand::stop, 0);
  EXPECT_FALSE(n.pdo_allowed());
  EXPECT_FALSE(n.emcy_allowed());
  EXPECT_TRUE(n.heartbeat_allowed());  // stopped nodes still produce heartbeats
  n.on_command(NmtCommand::reset_node, 0x30);
  EXPECT_FALSE(n.pdo_allowed());
  EXPECT_EQ(n.resets(), 1u);
}

TEST(Nmt, ByteConversions) {
  for (int b = 0; b < 256; ++b) {
    const auto c = nmt_command_from_byte(static_cast<uint8_t>(b));
    EXPECT_EQ(c.has_value(), b == 1 || b == 2 || b == 0x80 || b == 0x81 || b == 0x82) << b;
    if (c) {
      EXPECT_EQ(static_cast<int>(*c), b);
    }
    const auto s = nmt_state_from_byte(static_cast<uint8_t>(b));
    EXPECT_EQ(s.has_value(), b == 0 || b == 4 || b == 5 || b == 0x7F) << b;
  }
  EXPECT_TRUE(valid_node_id(1));
  EXPECT_TRUE(valid_node_id(127));
  EXPECT_FALSE(valid_node_id(0));
  EXPECT_FALSE(valid_node_id(128));
}

}  // namespace
}  // namespace rigdrive::hal
