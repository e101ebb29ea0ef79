// Seqlock snapshot: one writer (the RT thread) publishes a trivially copyable struct, any number
// of readers copy it. The writer never waits; a reader retries while a write is in progress.
// The payload is stored as relaxed atomic words, so concurrent access is not a data race in the
// C++ memory model (a plain memcpy under a seqlock formally is).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace rigdrive::daemon {

template <typename T>
class Seqlock {
  static_assert(std::is_trivially_copyable_v<T>, "snapshots are copied word by word");
  static constexpr std::size_t kWords = (sizeof(T) + sizeof(uint64_t) - 1) / sizeof(uint64_t);

 public:
  Seqlock() noexcept { store(T{}); }

  // Writer side (single writer). Wait-free.
  void store(const T& value) noexcept {
    std::array<uint64_t, kWords> buf{};
    std::memcpy(buf.data(), &value, sizeof(T));
    const uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: write in progress
    std::atomic_thread_fence(std::memory_order_release);
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(buf[i], std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }

  // Reader side: one attempt. False if a write overlapped (try again).
  bool try_load(T& out) const noexcept {
    const uint64_t s0 = seq_.load(std::memory_order_acquire);
    if (s0 & 1u) return false;
    std::array<uint64_t, kWords> buf{};
    for (std::size_t i = 0; i < kWords; ++i) buf[i] = words_[i].load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if (seq_.load(std::memory_order_relaxed) != s0) return false;
    std::memcpy(static_cast<void*>(&out), buf.data(), sizeof(T));
    return true;
  }

  // Reader side: retries until consistent (the writer holds the odd state for ~1 µs at most).
  T load() const noexcept {
    T out{};
    while (!try_load(out)) {
    }
    return out;
  }

  // Number of completed stores (for tests / freshness checks).
  [[nodiscard]] uint64_t version() const noexcept {
    return seq_.load(std::memory_order_acquire) / 2;
  }

 private:
  std::atomic<uint64_t> seq_{0};
  std::array<std::atomic<uint64_t>, kWords> words_{};
};

}  // namespace rigdrive::daemon
