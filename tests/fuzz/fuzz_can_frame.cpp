// CAN frame decoder (hal/src/codec/protocol.cpp): any frame decodes without UB to a message or an
// error; a decoded frame re-encodes to the same id, length and payload bytes (the codec's
// promise: decode is exact on the wire); the Codec's counters account for every frame.
#include <variant>

#include "fuzz_check.hpp"
#include "rigdrive/hal/codec/protocol.hpp"

using namespace rigdrive;

namespace {
template <class... F>
struct Overload : F... {
  using F::operator()...;
};
template <class... F>
Overload(F...) -> Overload<F...>;

hal::CanFrame encode_any(const hal::Message& m, const hal::NodeIds& ids) {
  return std::visit(Overload{[](const hal::NmtMessage& x) { return hal::encode(x); },
                             [](const hal::SyncMessage& x) { return hal::encode(x); },
                             [](const hal::HeartbeatMessage& x) { return hal::encode(x); },
                             [](const hal::EmcyMessage& x) { return hal::encode(x); },
                             [&](const auto& x) { return hal::encode(x, ids); }},
                    m);
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  fuzz::Bytes in(data, size);
  hal::NodeIds ids;  // the rig's defaults, or other valid ids chosen by the input
  if (in.u8() & 1) {
    ids.drive = static_cast<uint8_t>(1 + in.u8() % 127);
    ids.encoder = static_cast<uint8_t>(1 + in.u8() % 127);
    ids.displacement = static_cast<uint8_t>(1 + in.u8() % 127);
    if (!hal::valid(ids)) ids = hal::NodeIds{};
  }
  hal::Codec codec(ids);
  uint64_t frames = 0;
  while (!in.empty()) {
    hal::CanFrame f;
    const uint8_t form = in.u8();
    // Mostly 11-bit ids; sometimes any 32-bit value (a FakeBus or a bad driver can deliver it).
    f.id = (form & 0x80) ? in.u32() : (in.u16() & hal::kStdIdMask);
    f.flags = (form & 0x40) ? static_cast<uint8_t>(form & 0x07) : uint8_t{0};
    f.dlc = static_cast<uint8_t>(form & 0x0F);  // 0..15: lengths above 8 must be refused
    for (auto& b : f.data) b = in.u8();
    hal::Message m;
    const hal::DecodeError e = codec.decode(f, m);
    ++frames;
    FUZZ_CHECK(!hal::to_string(e).empty(), "to_string(DecodeError)");
    if (e != hal::DecodeError::ok) continue;
    FUZZ_CHECK(f.flags == 0, "decoded a frame with flags 0x%x", f.flags);
    FUZZ_CHECK(f.id <= hal::kStdIdMask, "decoded an id beyond 11 bits: 0x%x", f.id);
    FUZZ_CHECK(f.dlc <= 8, "decoded dlc %u", f.dlc);
    const hal::CanFrame back = encode_any(m, ids);
    FUZZ_CHECK(back.id == f.id && back.dlc == f.dlc && back.flags == 0,
               "round trip: id 0x%x dlc %u -> id 0x%x dlc %u", f.id, f.dlc, back.id, back.dlc);
    FUZZ_CHECK(std::memcmp(back.data.data(), f.data.data(), f.dlc) == 0,
               "round trip: payload of 0x%x differs", f.id);
    hal::Message again;
    FUZZ_CHECK(hal::decode(back, ids, again) == hal::DecodeError::ok && again.index() == m.index(),
               "re-decode of 0x%x", back.id);
  }
  const hal::DecodeCounters& c = codec.counters();
  FUZZ_CHECK(c.ok + c.rejected() == frames, "counters %llu + %llu != %llu",
             static_cast<unsigned long long>(c.ok), static_cast<unsigned long long>(c.rejected()),
             static_cast<unsigned long long>(frames));
  return 0;
}
