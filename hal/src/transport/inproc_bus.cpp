#include "rigdrive/hal/transport/inproc_bus.hpp"

#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <climits>

namespace rigdrive::hal {

namespace {
std::size_t round_up_pow2(std::size_t n) {
  std::size_t p = 1;
  while (p < n) p <<= 1;
  return p;
}

uint32_t* futex_word(std::atomic<uint32_t>& a) noexcept {
  static_assert(sizeof(std::atomic<uint32_t>) == sizeof(uint32_t));
  return reinterpret_cast<uint32_t*>(&a);
}
}  // namespace

InProcessEnd::InProcessEnd(std::size_t capacity, bool lockstep_master, int64_t lockstep_timeout_ns)
    : ring_(new CanFrame[round_up_pow2(capacity < 2 ? 2 : capacity)]),
      mask_(round_up_pow2(capacity < 2 ? 2 : capacity) - 1),
      lockstep_master_(lockstep_master),
      lockstep_timeout_ns_(lockstep_timeout_ns) {}

bool InProcessEnd::push(const CanFrame& f) noexcept {
  if (closed_.load(std::memory_order_acquire)) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  const uint64_t tail = tail_.load(std::memory_order_relaxed);
  const uint64_t head = head_.load(std::memory_order_acquire);
  if (tail - head > mask_) {
    dropped_.fetch_add(1, std::memory_order_relaxed);  // like SO_RXQ_OVFL: receiver too slow
    return false;
  }
  CanFrame& slot = ring_[tail & mask_];
  slot = f;
  slot.rx_timestamp_ns = monotonic_now_ns();
  tail_.store(tail + 1, std::memory_order_release);
  if (!lazy(f.id)) wake();
  return true;
}

bool InProcessEnd::lazy(uint32_t id) const noexcept {
  for (std::size_t i = 0; i < lazy_count_; ++i) {
    if (lazy_ids_[i] == id) return true;
  }
  return false;
}

void InProcessEnd::set_lazy_ids(std::initializer_list<uint32_t> ids) noexcept {
  lazy_count_ = 0;
  for (const uint32_t id : ids) {
    if (lazy_count_ == kMaxLazyIds) break;
    lazy_ids_[lazy_count_++] = id;
  }
}

bool InProcessEnd::pop(CanFrame& out) noexcept {
  const uint64_t head = head_.load(std::memory_order_relaxed);
  if (head == tail_.load(std::memory_order_acquire)) return false;
  out = ring_[head & mask_];
  head_.store(head + 1, std::memory_order_release);
  return true;
}

void InProcessEnd::wake() noexcept {
  // seq_cst on both sides (here and in wait()): either the waiter's count is seen here, or the
  // waiter's futex call sees the new word and does not sleep. A thread that only ran late (the
  // simulator preempting the loop on its CPU) needs no system call.
  wake_seq_.fetch_add(1, std::memory_order_seq_cst);
  if (waiters_.load(std::memory_order_seq_cst) == 0) return;
  ::syscall(SYS_futex, futex_word(wake_seq_), FUTEX_WAKE_PRIVATE, INT_MAX, nullptr, nullptr, 0);
}

void InProcessEnd::wait(uint32_t seen, int64_t until_ns) noexcept {
  if (until_ns <= monotonic_now_ns()) return;
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(until_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(until_ns % 1'000'000'000);
  // Absolute CLOCK_MONOTONIC timeout; returns at once if the word already moved on (EAGAIN),
  // on a wake, a signal (EINTR) or the timeout; the caller re-checks in every case.
  waiters_.fetch_add(1, std::memory_order_seq_cst);
  ::syscall(SYS_futex, futex_word(wake_seq_), FUTEX_WAIT_BITSET_PRIVATE, seen, &ts, nullptr,
            FUTEX_BITSET_MATCH_ANY);
  waiters_.fetch_sub(1, std::memory_order_relaxed);
}

bool InProcessEnd::peer_quiescent() const noexcept {
  if (peer_->closed()) return true;
  return peer_->idle_at_.load(std::memory_order_acquire) == sent_.load(std::memory_order_relaxed);
}

SendResult InProcessEnd::send(const CanFrame& frame) noexcept {
  if (frame.dlc > 8) return SendResult::error;
  frames_out_.fetch_add(1, std::memory_order_relaxed);
  // A frame nobody can take (peer closed or its queue full) is lost on the wire, as on CAN.
  if (peer_->push(frame)) sent_.fetch_add(1, std::memory_order_relaxed);
  return SendResult::ok;
}

ReceiveResult InProcessEnd::receive(CanFrame& out, int64_t deadline_ns) noexcept {
  for (;;) {
    const uint32_t seq = wake_seq_.load(std::memory_order_acquire);
    if (pop(out)) {
      frames_in_.fetch_add(1, std::memory_order_relaxed);
      return ReceiveResult::frame;
    }
    if (!lockstep_master_) {
      // Nothing left: everything taken so far is processed (answers already sent).
      const uint64_t head = head_.load(std::memory_order_relaxed);
      if (idle_at_.load(std::memory_order_relaxed) != head) {
        idle_at_.store(head, std::memory_order_release);
        peer_->wake();
      }
    }
    const int64_t now = monotonic_now_ns();
    if (now < deadline_ns) {
      wait(seq, deadline_ns);
      continue;
    }
    if (!lockstep_master_) return ReceiveResult::timeout;
    // Lock-step master past its deadline: done once the nodes end has caught up.
    if (peer_quiescent()) {
      if (pop(out)) {
        frames_in_.fetch_add(1, std::memory_order_relaxed);
        return ReceiveResult::frame;
      }
      return ReceiveResult::timeout;
    }
    const int64_t give_up = deadline_ns + lockstep_timeout_ns_;
    if (now >= give_up) return ReceiveResult::timeout;
    peer_->wake();  // its queue may hold only lazy frames, which did not wake it
    wait(seq, give_up);
  }
}

BusCounters InProcessEnd::counters() const noexcept {
  BusCounters c;
  c.frames_in = frames_in_.load(std::memory_order_relaxed);
  c.frames_out = frames_out_.load(std::memory_order_relaxed);
  c.dropped = dropped_.load(std::memory_order_relaxed);
  return c;
}

std::size_t InProcessEnd::pending() const noexcept {
  return static_cast<std::size_t>(tail_.load(std::memory_order_acquire) -
                                  head_.load(std::memory_order_acquire));
}

void InProcessEnd::close() noexcept {
  closed_.store(true, std::memory_order_release);
  wake();
  peer_->wake();
}

InProcessBus::InProcessBus() : InProcessBus(Options{}) {}

InProcessBus::InProcessBus(const Options& options)
    : options_(options),
      master_(new InProcessEnd(options.capacity, options.lockstep, options.lockstep_timeout_ns)),
      nodes_(new InProcessEnd(options.capacity, false, 0)) {
  master_->peer_ = nodes_.get();
  nodes_->peer_ = master_.get();
}

}  // namespace rigdrive::hal
