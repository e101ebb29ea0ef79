// Shared by the libFuzzer harnesses (tests/fuzz/fuzz_*.cpp) and their GCC regression replay:
// FUZZ_CHECK states a property; a violation prints it and aborts, which libFuzzer reports as a
// crash (the input is kept) and the replay test as a failure.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string_view>

#define FUZZ_CHECK(cond, ...)                                                            \
  do {                                                                                   \
    if (!(cond)) {                                                                       \
      std::fprintf(stderr, "%s:%d: property violated: %s\n", __FILE__, __LINE__, #cond); \
      std::fprintf(stderr, "  " __VA_ARGS__);                                            \
      std::fprintf(stderr, "\n");                                                        \
      std::abort();                                                                      \
    }                                                                                    \
  } while (0)

namespace rigdrive::fuzz {

// Consumes bytes from the front of the input (zeros when exhausted).
class Bytes {
 public:
  Bytes(const uint8_t* data, std::size_t size) : p_(data), n_(size) {}
  uint8_t u8() {
    if (n_ == 0) return 0;
    --n_;
    return *p_++;
  }
  uint16_t u16() { return static_cast<uint16_t>(u8() | (u8() << 8)); }
  uint32_t u32() { return static_cast<uint32_t>(u16() | (static_cast<uint32_t>(u16()) << 16)); }
  uint64_t u64() { return u32() | (static_cast<uint64_t>(u32()) << 32); }
  [[nodiscard]] bool empty() const { return n_ == 0; }
  [[nodiscard]] std::string_view rest() const { return {reinterpret_cast<const char*>(p_), n_}; }

 private:
  const uint8_t* p_;
  std::size_t n_;
};

}  // namespace rigdrive::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size);
