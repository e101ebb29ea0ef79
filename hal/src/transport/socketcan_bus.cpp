#include "rigdrive/hal/transport/socketcan_bus.hpp"

#include <errno.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstring>

namespace rigdrive::hal {

std::string describe_can_errno(int err) {
  std::string s = strerrordesc_np(err) ? strerrordesc_np(err) : "unknown error";
  switch (err) {
    case EAFNOSUPPORT:
      s += " (kernel has no CAN support: modprobe can can-raw vcan, or run the vcan tests in "
           "scripts/vcan-vm)";
      break;
    case ENODEV:
      s += " (no such CAN interface; create it: ip link add dev vcan0 type vcan)";
      break;
    case ENETDOWN:
      s += " (interface is down: ip link set up dev <iface>)";
      break;
    case EPERM:
    case EACCES:
      s += " (permission denied)";
      break;
    default:
      break;
  }
  return s;
}

namespace {
std::string fail(const std::string& iface, const char* what, int err) {
  return iface + ": " + what + ": " + describe_can_errno(err);
}
int64_t realtime_now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
// CLOCK_REALTIME - CLOCK_MONOTONIC, from the tightest of three mono/real/mono bracketings (an
// interrupt between the reads would otherwise shift the converted stamps by its duration).
// mono_now_ns: CLOCK_MONOTONIC at the measurement.
int64_t realtime_minus_monotonic_ns(int64_t& mono_now_ns) noexcept {
  int64_t best_gap = INT64_MAX;
  int64_t best = 0;
  for (int i = 0; i < 3; ++i) {
    const int64_t m1 = monotonic_now_ns();
    const int64_t r = realtime_now_ns();
    const int64_t m2 = monotonic_now_ns();
    if (m2 - m1 < best_gap) {
      best_gap = m2 - m1;
      best = r - (m1 + (m2 - m1) / 2);
      mono_now_ns = m2;
    }
  }
  return best;
}
}  // namespace

int64_t RxStampConverter::to_monotonic(int64_t stamp_real_ns, int64_t offset_ns,
                                       int64_t mono_now_ns) noexcept {
  if (have_ && (offset_ns - offset_ > kStepNs || offset_ - offset_ns > kStepNs)) {
    prev_offset_ = offset_;
    have_prev_ = true;
    ++steps_;
  }
  offset_ = offset_ns;  // small changes (slew, measurement noise) are followed
  const auto plausible = [&](int64_t t) {
    return t <= mono_now_ns + kSlackNs && (!have_ || t >= last_ - kSlackNs);
  };
  int64_t t = stamp_real_ns - offset_;
  if (!plausible(t) && have_prev_ && plausible(stamp_real_ns - prev_offset_))
    t = stamp_real_ns - prev_offset_;
  t = std::min(t, mono_now_ns);  // never in the future
  last_ = have_ ? std::max(last_, t) : t;
  have_ = true;
  return t;
}

std::unique_ptr<SocketCanBus> SocketCanBus::open(const SocketCanOptions& o, std::string* error) {
  auto set_error = [&](std::string msg) {
    if (error) *error = std::move(msg);
  };
  const std::string& iface = o.interface;
  if (iface.empty() || iface.size() >= IFNAMSIZ) {
    set_error("'" + iface + "': invalid CAN interface name (1.." + std::to_string(IFNAMSIZ - 1) +
              " characters)");
    return nullptr;
  }
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    set_error(fail(iface, "socket(AF_CAN, CAN_RAW)", errno));
    return nullptr;
  }
  auto close_fail = [&](const char* what, int err) {
    ::close(fd);
    set_error(fail(iface, what, err));
    return nullptr;
  };

  ifreq ifr{};
  std::memcpy(ifr.ifr_name, iface.c_str(), iface.size() + 1);
  if (::ioctl(fd, SIOCGIFINDEX, &ifr) < 0) return close_fail("no such interface", errno);
  const int ifindex = ifr.ifr_ifindex;
  if (::ioctl(fd, SIOCGIFFLAGS, &ifr) == 0 && !(ifr.ifr_flags & IFF_UP)) {
    return close_fail("interface state", ENETDOWN);
  }

  // Kernel filter: exact standard data frames only (EFF and RTR bits must be clear).
  if (!o.accept_ids.empty()) {
    std::vector<can_filter> filters;
    filters.reserve(o.accept_ids.size());
    for (uint32_t id : o.accept_ids) {
      filters.push_back(can_filter{id & CAN_SFF_MASK, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG});
    }
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(),
                     static_cast<socklen_t>(filters.size() * sizeof(can_filter))) < 0) {
      return close_fail("setsockopt(CAN_RAW_FILTER)", errno);
    }
  }
  const can_err_mask_t err_mask = o.error_frames ? CAN_ERR_MASK : 0;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0) {
    return close_fail("setsockopt(CAN_RAW_ERR_FILTER)", errno);
  }
  const int own = o.receive_own ? 1 : 0;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &own, sizeof own) < 0) {
    return close_fail("setsockopt(CAN_RAW_RECV_OWN_MSGS)", errno);
  }
  const int one = 1;
  if (::setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0) {
    return close_fail("setsockopt(SO_RXQ_OVFL)", errno);
  }
  if (::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) < 0) {
    return close_fail("setsockopt(SO_TIMESTAMPNS)", errno);
  }
  if (o.receive_buffer_bytes > 0) {
    // FORCE needs CAP_NET_ADMIN; fall back to the capped request.
    if (::setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &o.receive_buffer_bytes,
                     sizeof o.receive_buffer_bytes) < 0) {
      ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &o.receive_buffer_bytes,
                   sizeof o.receive_buffer_bytes);
    }
  }
  int rcvbuf = 0;
  socklen_t len = sizeof rcvbuf;
  ::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, &len);

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifindex;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    return close_fail("bind", errno);
  }
  return std::unique_ptr<SocketCanBus>(new SocketCanBus(fd, iface, rcvbuf));
}

SocketCanBus::SocketCanBus(int fd, std::string interface, int rcvbuf_bytes)
    : fd_(fd), interface_(std::move(interface)), rcvbuf_bytes_(rcvbuf_bytes) {}

SocketCanBus::~SocketCanBus() {
  if (fd_ >= 0) ::close(fd_);
}

SendResult SocketCanBus::send(const CanFrame& frame) noexcept {
  if (frame.dlc > CAN_MAX_DLEN) {
    ++counters_.errors;
    last_errno_ = EINVAL;
    return SendResult::error;
  }
  can_frame cf{};
  if (frame.flags & kFrameError) {
    cf.can_id = (frame.id & CAN_ERR_MASK) | CAN_ERR_FLAG;
  } else if (frame.flags & kFrameExtended) {
    cf.can_id = (frame.id & CAN_EFF_MASK) | CAN_EFF_FLAG;
  } else {
    cf.can_id = frame.id & CAN_SFF_MASK;
  }
  if (frame.flags & kFrameRtr) cf.can_id |= CAN_RTR_FLAG;
  cf.len = frame.dlc;
  std::memcpy(cf.data, frame.data.data(), frame.dlc);
  for (;;) {
    const ssize_t n = ::send(fd_, &cf, sizeof cf, MSG_DONTWAIT);
    if (n == static_cast<ssize_t>(sizeof cf)) {
      ++counters_.frames_out;
      return SendResult::ok;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == ENOBUFS)) {
      // The interface queue is full: drop this frame, let the loop retry next cycle.
      ++counters_.tx_would_block;
      return SendResult::would_block;
    }
    last_errno_ = n < 0 ? errno : EIO;
    ++counters_.errors;
    return SendResult::error;
  }
}

int SocketCanBus::read_one(CanFrame& out) noexcept {
  can_frame cf{};
  iovec iov{&cf, sizeof cf};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(uint32_t)) + 64];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof control;
  ssize_t n;
  do {
    n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
  } while (n < 0 && errno == EINTR);
  if (n < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK) return 0;
    last_errno_ = errno;
    ++counters_.errors;
    return -1;
  }
  int64_t stamp_real_ns = 0;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SO_TIMESTAMPNS) {
      timespec ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      stamp_real_ns = static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
    } else if (c->cmsg_type == SO_RXQ_OVFL) {
      uint32_t dropped = 0;
      std::memcpy(&dropped, CMSG_DATA(c), sizeof dropped);
      counters_.dropped = dropped;  // cumulative count of this socket
    }
  }
  if (n != static_cast<ssize_t>(sizeof cf) || cf.len > CAN_MAX_DLEN) {
    ++counters_.rejected;  // CAN FD or truncated: not for us
    return 2;
  }
  out = CanFrame{};
  if (cf.can_id & CAN_ERR_FLAG) {
    out.id = cf.can_id & CAN_ERR_MASK;
    out.flags = kFrameError;
  } else if (cf.can_id & CAN_EFF_FLAG) {
    out.id = cf.can_id & CAN_EFF_MASK;
    out.flags = kFrameExtended;
  } else {
    out.id = cf.can_id & CAN_SFF_MASK;
  }
  if (cf.can_id & CAN_RTR_FLAG) out.flags |= kFrameRtr;
  out.dlc = cf.len;
  std::memcpy(out.data.data(), cf.data, cf.len);
  // Kernel stamps are CLOCK_REALTIME; shift them onto CLOCK_MONOTONIC with the current offset
  // (robust to a step of the realtime clock: RxStampConverter).
  if (stamp_real_ns != 0) {
    int64_t mono_now = 0;
    const int64_t offset = realtime_minus_monotonic_ns(mono_now);
    out.rx_timestamp_ns = stamps_.to_monotonic(stamp_real_ns, offset, mono_now);
  } else {
    out.rx_timestamp_ns = monotonic_now_ns();
  }
  return 1;
}

ReceiveResult SocketCanBus::receive(CanFrame& out, int64_t deadline_ns) noexcept {
  for (;;) {
    const int r = read_one(out);
    if (r < 0) return ReceiveResult::error;
    if (r == 1) {
      if (out.flags & kFrameError) {
        ++counters_.error_frames;
        state_ = next_bus_state(state_, out);
        continue;
      }
      ++counters_.frames_in;
      return ReceiveResult::frame;
    }
    if (r == 2) continue;  // rejected frame, keep reading
    const int64_t remaining = deadline_ns - monotonic_now_ns();
    if (remaining <= 0) return ReceiveResult::timeout;
    pollfd pfd{fd_, POLLIN, 0};
    const timespec ts{static_cast<time_t>(remaining / 1'000'000'000),
                      static_cast<long>(remaining % 1'000'000'000)};
    const int pr = ::ppoll(&pfd, 1, &ts, nullptr);
    if (pr < 0 && errno != EINTR) {
      last_errno_ = errno;
      ++counters_.errors;
      return ReceiveResult::error;
    }
    if (pr > 0 && (pfd.revents & (POLLERR | POLLNVAL))) {
      int err = EBADF;
      socklen_t elen = sizeof err;
      if (pfd.revents & POLLERR) ::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &elen);
      if (err != 0) {  // e.g. ENETDOWN when the interface goes down under us
        last_errno_ = err;
        ++counters_.errors;
        return ReceiveResult::error;
      }
    }
  }
}

}  // namespace rigdrive::hal
