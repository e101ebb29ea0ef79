// SocketCanBus on real vcan: kernel filters, receive timestamps, error frames -> bus state,
// the SO_RXQ_OVFL drop counter under a flood, and interop with can-utils (cansend, candump)
// with values read through hal/rig.dbc. Functional assertions only (TCG guest timing jitters).
#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "dbc_parser.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "vcan_env.hpp"

namespace rigdrive::hal {
namespace {

using test::ms;
using test::open_vcan;

CanFrame data_frame(uint32_t id, uint8_t b0) {
  CanFrame f;
  f.id = id;
  f.dlc = 2;
  f.data[0] = b0;
  f.data[1] = 0xAA;
  return f;
}

// Drains anything left over from an earlier test.
void drain(CanBus& bus) {
  CanFrame f;
  while (bus.receive(f, 0) == ReceiveResult::frame) {
  }
}

TEST(Vcan, KernelFilterPassesOnlyTheRigIds) {
  auto rx = open_vcan({0x1A0, 0x190});
  auto tx = open_vcan();
  ASSERT_TRUE(rx && tx);
  drain(*rx);
  for (uint32_t id : {0x123u, 0x1A0u, 0x1A1u, 0x190u, 0x7FFu}) {
    ASSERT_EQ(tx->send(data_frame(id, 1)), SendResult::ok);
  }
  CanFrame ext = data_frame(0x1A0, 2);
  ext.flags = kFrameExtended;  // same numeric id but 29-bit: must not pass the filter
  ASSERT_EQ(tx->send(ext), SendResult::ok);
  std::vector<uint32_t> got;
  CanFrame f;
  while (rx->receive(f, monotonic_now_ns() + ms(500)) == ReceiveResult::frame) got.push_back(f.id);
  EXPECT_EQ(got, (std::vector<uint32_t>{0x1A0, 0x190}));
  EXPECT_EQ(rx->counters().frames_in, 2u);
  EXPECT_EQ(tx->counters().frames_out, 6u);
}

TEST(Vcan, ReceiveTimestampsAreMonotonicAndOrdered) {
  auto rx = open_vcan({0x321});
  auto tx = open_vcan();
  ASSERT_TRUE(rx && tx);
  drain(*rx);
  int64_t previous = 0;
  for (int i = 0; i < 20; ++i) {
    const int64_t before = monotonic_now_ns();
    ASSERT_EQ(tx->send(data_frame(0x321, static_cast<uint8_t>(i))), SendResult::ok);
    CanFrame f;
    ASSERT_EQ(rx->receive(f, before + ms(2000)), ReceiveResult::frame);
    const int64_t after = monotonic_now_ns();
    EXPECT_EQ(f.data[0], i);
    // Kernel stamp (converted to CLOCK_MONOTONIC) lies between the send and our wake-up; allow
    // 1 ms for the realtime->monotonic offset read a little after the stamp.
    EXPECT_GE(f.rx_timestamp_ns, before - ms(1));
    EXPECT_LE(f.rx_timestamp_ns, after + ms(1));
    // Ordered, up to the same 1 ms allowance for the clock conversion.
    EXPECT_GE(f.rx_timestamp_ns, previous - ms(1));
    previous = f.rx_timestamp_ns;
  }
}

TEST(Vcan, ReceiveTimesOutAtTheDeadline) {
  auto rx = open_vcan({0x7F0});
  ASSERT_TRUE(rx);
  CanFrame f;
  const int64_t deadline = monotonic_now_ns() + ms(50);
  EXPECT_EQ(rx->receive(f, deadline), ReceiveResult::timeout);
  EXPECT_GE(monotonic_now_ns(), deadline);               // never returns early
  EXPECT_EQ(rx->receive(f, 0), ReceiveResult::timeout);  // past deadline: one poll
}

TEST(Vcan, ErrorFramesChangeTheBusState) {
  auto rx = open_vcan({0x100});
  auto tx = open_vcan();
  ASSERT_TRUE(rx && tx);
  EXPECT_EQ(rx->bus_state(), BusState::error_active);
  auto inject = [&](uint32_t cls, uint8_t crtl) {
    CanFrame e;
    e.flags = kFrameError;
    e.id = cls;
    e.dlc = 8;
    e.data[1] = crtl;
    ASSERT_EQ(tx->send(e), SendResult::ok) << "errno " << tx->last_error();
    CanFrame f;
    // Error frames are consumed by receive(): it times out but updates the state.
    EXPECT_EQ(rx->receive(f, monotonic_now_ns() + ms(300)), ReceiveResult::timeout);
  };
  inject(CAN_ERR_CRTL, CAN_ERR_CRTL_TX_PASSIVE);
  EXPECT_EQ(rx->bus_state(), BusState::error_passive);
  inject(CAN_ERR_BUSOFF, 0);
  EXPECT_EQ(rx->bus_state(), BusState::bus_off);
  inject(CAN_ERR_RESTARTED, 0);
  EXPECT_EQ(rx->bus_state(), BusState::restarted);
  EXPECT_EQ(rx->counters().error_frames, 3u);
  EXPECT_EQ(rx->counters().frames_in, 0u);
}

TEST(Vcan, FloodOverflowsTheReceiveQueueAndIsCounted) {
  auto rx = open_vcan({0x155}, 4096);  // tiny buffer: the kernel must drop
  auto tx = open_vcan();
  ASSERT_TRUE(rx && tx);
  drain(*rx);
  int sent = 0;
  for (int i = 0; i < 3000; ++i) {
    if (tx->send(data_frame(0x155, static_cast<uint8_t>(i))) == SendResult::ok) ++sent;
  }
  const auto txc = tx->counters();
  EXPECT_EQ(static_cast<uint64_t>(sent) + txc.tx_would_block + txc.errors, 3000u);
  CanFrame f;
  uint64_t got = 0;
  while (rx->receive(f, monotonic_now_ns() + ms(300)) == ReceiveResult::frame) ++got;
  // The kernel stamps the drop count on the next frame it queues: send one after the drain.
  ASSERT_EQ(tx->send(data_frame(0x155, 0)), SendResult::ok);
  ++sent;
  while (rx->receive(f, monotonic_now_ns() + ms(300)) == ReceiveResult::frame) ++got;
  const auto c = rx->counters();
  EXPECT_EQ(c.frames_in, got);
  EXPECT_GT(c.dropped, 0u) << "received " << got << " of " << sent;
  EXPECT_LE(got + c.dropped, static_cast<uint64_t>(sent));
  EXPECT_GT(got, 0u);
}

const test::Dbc& dbc() {
  static const test::Dbc d = test::Dbc::load(RIGDRIVE_DBC_FILE);
  return d;
}

std::string hex_bytes(const CanFrame& f) {
  std::string s;
  char b[3];
  for (int i = 0; i < f.dlc; ++i) {
    std::snprintf(b, sizeof b, "%02X", f.data[i]);
    s += b;
  }
  return s;
}

TEST(Vcan, CansendFramesReachTheHalAndDecode) {
  auto rx = open_vcan({0x1A0});
  ASSERT_TRUE(rx);
  drain(*rx);
  // Encoder TPDO: theta = 1.5 rev (1572864 counts), theta_dot = -2 rev/s (-2097152 counts/s).
  const EncoderTpdo expect{1572864, -2097152};
  const std::string cmd =
      "cansend " + test::vcan_interface() + " 1A0#" + hex_bytes(encode(expect, NodeIds{}));
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  CanFrame f;
  ASSERT_EQ(rx->receive(f, monotonic_now_ns() + ms(3000)), ReceiveResult::frame);
  Message m;
  ASSERT_EQ(decode(f, NodeIds{}, m), DecodeError::ok);
  EXPECT_EQ(std::get<EncoderTpdo>(m).position_counts, expect.position_counts);
  EXPECT_EQ(std::get<EncoderTpdo>(m).velocity_counts_per_s, expect.velocity_counts_per_s);
  EXPECT_NEAR(scaling::counts_to_rad(std::get<EncoderTpdo>(m).position_counts),
              1.5 * 2 * 3.14159265358979, 1e-9);
}

TEST(Vcan, HalFramesShowUpInCandumpWithTheDbcValues) {
  auto tx = open_vcan();
  ASSERT_TRUE(tx);
  const DisplacementTpdo d{19'000'123, -4'567'890};  // x = 19.000123 mm, y = -4.56789 mm
  const CanFrame frame = encode(d, NodeIds{});
  int pipefd[2];
  ASSERT_EQ(pipe(pipefd), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    dup2(pipefd[1], 1);
    close(pipefd[0]);
    const std::string filter = test::vcan_interface() + ",1B0:7FF";
    execlp("timeout", "timeout", "20", "candump", "-L", "-n", "1", filter.c_str(),
           static_cast<char*>(nullptr));
    _exit(127);
  }
  close(pipefd[1]);
  // candump needs a moment to open its socket: resend until it has seen one frame and exits.
  int status = 0;
  const int64_t give_up = monotonic_now_ns() + ms(20000);
  while (waitpid(pid, &status, WNOHANG) == 0 && monotonic_now_ns() < give_up) {
    tx->send(frame);
    usleep(100'000);
  }
  std::string out;
  char buf[512];
  ssize_t n;
  while ((n = read(pipefd[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<size_t>(n));
  close(pipefd[0]);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "candump: " << out;
  // candump -L: "(1700000000.123456) vcan0 1B0#7B..."
  const auto hash = out.find('#');
  ASSERT_NE(hash, std::string::npos) << out;
  EXPECT_EQ(out.substr(hash - 3, 3), "1B0") << out;
  const std::string hex = out.substr(hash + 1, 16);
  std::array<uint8_t, 8> data{};
  for (int i = 0; i < 8; ++i) {
    data[i] = static_cast<uint8_t>(std::stoul(hex.substr(2 * i, 2), nullptr, 16));
  }
  ASSERT_TRUE(dbc().errors.empty());
  const auto& m = dbc().messages.at(0x1B0);
  EXPECT_NEAR(m.signal("Displacement_RotorX")->physical(data), 0.019000123, 1e-12);
  EXPECT_NEAR(m.signal("Displacement_RotorY")->physical(data), -0.00456789, 1e-12);
  EXPECT_EQ(m.signal("Displacement_RotorX")->unit, "m");
}

}  // namespace
}  // namespace rigdrive::hal
