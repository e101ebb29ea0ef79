// The Θ file loader (daemon/core/src/persistence.cpp, parse_theta: what load_theta runs on the
// file's text). Two modes chosen by the first byte:
//  - text: any bytes are loaded or reported corrupt/incompatible with a message, never a throw;
//    a loaded record has the promised shape, finite values and the right checksum;
//  - record: a record built from the input (shape, doubles, controller name) is written with
//    theta_text and read back: loaded and bit-identical when all values are finite, corrupt
//    otherwise; any single byte flipped in the text is never loaded as a different record.
#include <cmath>
#include <cstring>
#include <string>
#include <tuple>

#include "fuzz_check.hpp"
#include "rigdrive/daemon/persistence.hpp"

using namespace rigdrive::daemon;

namespace {
bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  rigdrive::fuzz::Bytes in(data, size);
  const uint8_t mode = in.u8();
  if ((mode & 1) == 0) {
    const std::string_view text = in.rest();
    const int rules = 1 + (mode >> 1) % 4;
    using Shape = std::tuple<const char*, int, int>;
    const Shape shapes[] = {{"afhinf", 100, 4}, {"x", rules, 2}};
    for (const auto& [name, r, o] : shapes) {
      const LoadResult res = parse_theta(text, name, r, o);
      if (res.status == LoadStatus::loaded) {
        FUZZ_CHECK(res.record.rules == r && res.record.outputs == o, "shape");
        const auto n = static_cast<std::size_t>(r * o);
        FUZZ_CHECK(res.record.theta_f.size() == n && res.record.theta_g.size() == n, "sizes");
        for (double v : res.record.theta_f) FUZZ_CHECK(std::isfinite(v), "non-finite loaded");
        for (double v : res.record.theta_g) FUZZ_CHECK(std::isfinite(v), "non-finite loaded");
        FUZZ_CHECK(res.message.empty(), "loaded with a message");
      } else if (res.status != LoadStatus::missing) {
        FUZZ_CHECK(!res.message.empty(), "refused without a message");
      } else {
        FUZZ_CHECK(false, "text reported as a missing file");
      }
    }
    return 0;
  }
  ThetaRecord rec;
  rec.rules = 1 + in.u8() % 8;
  rec.outputs = 1 + in.u8() % 4;
  const std::size_t name_len = in.u8() % 12;
  for (std::size_t i = 0; i < name_len; ++i) rec.controller.push_back(static_cast<char>(in.u8()));
  bool finite = true;
  for (auto* v : {&rec.theta_f, &rec.theta_g}) {
    for (int i = 0; i < rec.rules * rec.outputs; ++i) {
      const uint64_t bits = in.u64();
      double d;
      std::memcpy(&d, &bits, sizeof d);
      finite = finite && std::isfinite(d);
      v->push_back(d);
    }
  }
  std::string text = theta_text(rec);
  FUZZ_CHECK(!text.empty() && text.back() == '\n', "theta_text");
  // A controller name that is not UTF-8 is written replaced: it then reads back as another name.
  const LoadResult back = parse_theta(text, rec.controller, rec.rules, rec.outputs);
  if (!finite) {
    FUZZ_CHECK(back.status == LoadStatus::corrupt, "non-finite record loaded (status %d)",
               static_cast<int>(back.status));
    return 0;
  }
  if (back.status == LoadStatus::loaded) {
    FUZZ_CHECK(
        same_bits(back.record.theta_f, rec.theta_f) && same_bits(back.record.theta_g, rec.theta_g),
        "round trip is not bit-exact");
  } else {
    FUZZ_CHECK(back.status == LoadStatus::incompatible, "own file refused as %d: %s",
               static_cast<int>(back.status), back.message.c_str());
  }
  // One flipped byte: either refused, or (a digit of the timestamp / whitespace) the same record.
  if (!in.empty()) {
    const std::size_t at = in.u16() % text.size();
    text[at] = static_cast<char>(text[at] ^ (in.u8() | 1));
    const LoadResult flipped = parse_theta(text, rec.controller, rec.rules, rec.outputs);
    if (flipped.status == LoadStatus::loaded) {
      FUZZ_CHECK(same_bits(flipped.record.theta_f, rec.theta_f) &&
                     same_bits(flipped.record.theta_g, rec.theta_g),
                 "a damaged file loaded as a different record (byte %zu)", at);
    }
  }
  return 0;
}
