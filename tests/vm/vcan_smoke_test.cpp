// Smoke test for the real-vcan test layer: two CAN_RAW sockets on $RIGDRIVE_VCAN (default vcan0)
// exchange frames through the kernel, with a kernel receive filter and SO_TIMESTAMP. It asserts
// function, never timing (under TCG emulation wake-ups can be several ms late). It FAILS — never
// skips — when AF_CAN or the interface is missing, so a broken harness cannot pass silently.
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <optional>
#include <string>

namespace {

std::string vcan_name() {
  const char* env = std::getenv("RIGDRIVE_VCAN");
  return (env != nullptr && *env != '\0') ? std::string(env) : std::string("vcan0");
}

class Fd {
 public:
  explicit Fd(int fd = -1) : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  Fd(Fd&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  Fd& operator=(Fd&& o) noexcept {
    if (this != &o) {
      reset();
      fd_ = o.fd_;
      o.fd_ = -1;
    }
    return *this;
  }
  ~Fd() { reset(); }
  [[nodiscard]] int get() const { return fd_; }
  [[nodiscard]] bool ok() const { return fd_ >= 0; }

 private:
  void reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int fd_;
};

// Opens a CAN_RAW socket bound to the test interface; records a fatal failure with the reason.
void open_bound(Fd& out) {
  const std::string name = vcan_name();
  Fd s(::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW));
  ASSERT_TRUE(s.ok()) << "socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: " << std::strerror(errno)
                      << " — this kernel has no SocketCAN; run the vcan tests via scripts/test.sh "
                         "(it uses scripts/vcan-vm when needed)";
  const unsigned idx = ::if_nametoindex(name.c_str());
  ASSERT_NE(idx, 0U) << "CAN interface '" << name << "' does not exist (" << std::strerror(errno)
                     << "); create it: ip link add dev " << name << " type vcan && ip link set up "
                     << name << " (or set RIGDRIVE_VCAN)";
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(idx);
  ASSERT_EQ(::bind(s.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0)
      << "bind to " << name << ": " << std::strerror(errno);
  out = std::move(s);
}

void set_filter(const Fd& s, canid_t id, canid_t mask) {
  const can_filter f{id, mask};
  ASSERT_EQ(::setsockopt(s.get(), SOL_CAN_RAW, CAN_RAW_FILTER, &f, sizeof f), 0)
      << "CAN_RAW_FILTER: " << std::strerror(errno);
}

void send_frame(const Fd& s, canid_t id, std::uint8_t len, std::uint8_t seed) {
  can_frame f{};
  f.can_id = id;
  f.len = len;
  for (std::uint8_t i = 0; i < len; ++i) f.data[i] = static_cast<std::uint8_t>(seed + i);
  const ssize_t n = ::write(s.get(), &f, sizeof f);
  ASSERT_EQ(n, static_cast<ssize_t>(sizeof f)) << "write: " << std::strerror(errno);
}

struct Received {
  can_frame frame{};
  std::optional<timeval> stamp;
};

// Waits up to timeout_ms for one frame; nullopt on timeout.
std::optional<Received> receive(const Fd& s, int timeout_ms) {
  pollfd p{s.get(), POLLIN, 0};
  const int r = ::poll(&p, 1, timeout_ms);
  if (r <= 0) return std::nullopt;
  Received out;
  iovec iov{&out.frame, sizeof out.frame};
  alignas(cmsghdr) char ctrl[CMSG_SPACE(sizeof(timeval)) + CMSG_SPACE(sizeof(std::uint32_t))];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = ctrl;
  msg.msg_controllen = sizeof ctrl;
  const ssize_t n = ::recvmsg(s.get(), &msg, MSG_DONTWAIT);
  if (n != static_cast<ssize_t>(sizeof(can_frame))) return std::nullopt;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
      timeval tv{};
      std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
      out.stamp = tv;
    }
  }
  return out;
}

double now_realtime() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

constexpr int kWaitMs = 2000;  // generous: function, not timing (TCG)

TEST(VcanSmoke, InterfaceExistsAndIsCan) {
  Fd s;
  ASSERT_NO_FATAL_FAILURE(open_bound(s));
  int loopback = 0;
  socklen_t len = sizeof loopback;
  // Any CAN_RAW sockopt read proves the socket is a real SocketCAN raw socket.
  EXPECT_EQ(::getsockopt(s.get(), SOL_CAN_RAW, CAN_RAW_LOOPBACK, &loopback, &len), 0);
  EXPECT_EQ(loopback, 1) << "vcan loopback to other sockets is on by default";
}

TEST(VcanSmoke, SendReceiveWithFilterAndTimestamp) {
  Fd tx;
  Fd rx;
  ASSERT_NO_FATAL_FAILURE(open_bound(tx));
  ASSERT_NO_FATAL_FAILURE(open_bound(rx));
  ASSERT_NO_FATAL_FAILURE(set_filter(rx, 0x123, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG));
  const int on = 1;
  ASSERT_EQ(::setsockopt(rx.get(), SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on), 0)
      << "SO_TIMESTAMP: " << std::strerror(errno);

  const double before = now_realtime();
  ASSERT_NO_FATAL_FAILURE(send_frame(tx, 0x100, 8, 0x40));  // rejected by rx's kernel filter
  ASSERT_NO_FATAL_FAILURE(send_frame(tx, 0x123, 5, 0x10));  // accepted
  const auto got = receive(rx, kWaitMs);
  ASSERT_TRUE(got.has_value()) << "no frame 0x123 within " << kWaitMs << " ms";
  EXPECT_EQ(got->frame.can_id, 0x123U);
  ASSERT_EQ(got->frame.len, 5U);
  for (std::uint8_t i = 0; i < 5; ++i) EXPECT_EQ(got->frame.data[i], 0x10 + i) << "byte " << int{i};
  ASSERT_TRUE(got->stamp.has_value()) << "no SCM_TIMESTAMP control message";
  const double stamp =
      static_cast<double>(got->stamp->tv_sec) + static_cast<double>(got->stamp->tv_usec) * 1e-6;
  EXPECT_GE(stamp, before - 1.0);
  EXPECT_LE(stamp, now_realtime() + 1.0);

  EXPECT_FALSE(receive(rx, 200).has_value()) << "the filtered-out frame 0x100 was delivered";
  // The sender does not see its own frames (CAN_RAW_RECV_OWN_MSGS is off by default).
  EXPECT_FALSE(receive(tx, 50).has_value()) << "sender received its own frame";
}

TEST(VcanSmoke, ExtendedIdsArriveInOrder) {
  Fd tx;
  Fd rx;
  ASSERT_NO_FATAL_FAILURE(open_bound(tx));
  ASSERT_NO_FATAL_FAILURE(open_bound(rx));
  // Accept extended ids 0x1ABCDE00..0x1ABCDEFF only.
  ASSERT_NO_FATAL_FAILURE(set_filter(rx, 0x1ABCDE00U | CAN_EFF_FLAG, 0x1FFFFF00U | CAN_EFF_FLAG));
  constexpr int kFrames = 64;
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_NO_FATAL_FAILURE(
        send_frame(tx, (0x1ABCDE00U + static_cast<canid_t>(i)) | CAN_EFF_FLAG, 8,
                   static_cast<std::uint8_t>(i)));
    ASSERT_NO_FATAL_FAILURE(send_frame(tx, 0x0AB, 1, 0));  // standard id: filtered out
  }
  for (int i = 0; i < kFrames; ++i) {
    const auto got = receive(rx, kWaitMs);
    ASSERT_TRUE(got.has_value()) << "frame " << i << " of " << kFrames << " missing";
    EXPECT_EQ(got->frame.can_id, (0x1ABCDE00U + static_cast<canid_t>(i)) | CAN_EFF_FLAG);
    EXPECT_EQ(got->frame.data[0], static_cast<std::uint8_t>(i));
  }
  EXPECT_FALSE(receive(rx, 100).has_value());
}

}  // namespace
