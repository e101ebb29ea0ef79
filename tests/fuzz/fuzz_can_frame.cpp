// CAN frame decoder (hal/src/codec/protocol.cpp): any frame decodes without UB to a message or an
// error; a decoded frame re-encodes to the same id, length and payload bytes (the codec's
// promise: decode is exact on the wire); the Codec's counters account for every frame. And the
// signal map's table (hal/codec/signal_map.hpp), what the master decodes with: any frame unpacks
// only at its slot's length, and for the rigdrive layout every sensor PDO the codec accepts
// unpacks to the same SI values as the codec's scaling (a differential check of the two).
#include <variant>

#include "fuzz_check.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"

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
  const hal::SignalTable table = hal::rigdrive_signal_table(ids);
  hal::SignalMap devices = hal::rigdrive_signal_map();
  (void)hal::apply_preset(devices, hal::NodeRole::encoder, "cia406");
  (void)hal::apply_preset(devices, hal::NodeRole::displacement, "cia401");
  const hal::SignalTable other(devices, std::get<hal::PdoPlan>(hal::plan_pdos(devices, {})), ids);
  uint64_t frames = 0;
  while (!in.empty()) {
    hal::CanFrame f;
    const uint8_t form = in.u8();
    // Mostly 11-bit ids; sometimes any 32-bit value (a FakeBus or a bad driver can deliver it).
    f.id = (form & 0x80) ? in.u32() : (in.u16() & hal::kStdIdMask);
    f.flags = (form & 0x40) ? static_cast<uint8_t>(form & 0x07) : uint8_t{0};
    f.dlc = static_cast<uint8_t>(form & 0x0F);  // 0..15: lengths above 8 must be refused
    for (auto& b : f.data) b = in.u8();
    std::array<int64_t, hal::kSignalCount> counts{};
    for (const hal::SignalTable* t : {&table, &other}) {
      const int n = t->rx_slot(f.id);
      if (n == hal::kNoSlot) continue;
      const bool unpacked = t->unpack(static_cast<std::size_t>(n), f, counts);
      FUZZ_CHECK(unpacked == (f.dlc == t->rx(static_cast<std::size_t>(n)).dlc),
                 "table unpacked 0x%x at dlc %u", f.id, f.dlc);
    }
    hal::Message m;
    const hal::DecodeError e = codec.decode(f, m);
    ++frames;
    if (e == hal::DecodeError::ok && f.flags == 0) {
      namespace sc = hal::scaling;
      const int n = table.rx_slot(f.id);
      const auto si = [&](hal::Signal s) { return table.to_si(s, counts[hal::index(s)]); };
      using S = hal::Signal;
      if (const auto* a = std::get_if<hal::DriveTpdo1>(&m)) {
        FUZZ_CHECK(n != hal::kNoSlot && table.unpack(static_cast<std::size_t>(n), f, counts),
                   "drive TPDO1 not in the table");
        FUZZ_CHECK(counts[hal::index(S::statusword)] == a->statusword, "statusword differs");
        FUZZ_CHECK(si(S::drive_position) == sc::counts_to_rad(a->position_counts),
                   "position differs");
      } else if (const auto* e4 = std::get_if<hal::EncoderTpdo>(&m)) {
        FUZZ_CHECK(n != hal::kNoSlot && table.unpack(static_cast<std::size_t>(n), f, counts),
                   "encoder TPDO not in the table");
        FUZZ_CHECK(si(S::stator_angle) == sc::counts_to_rad(e4->position_counts), "angle differs");
        FUZZ_CHECK(si(S::stator_rate) == sc::counts_per_s_to_radps(e4->velocity_counts_per_s),
                   "rate differs");
      } else if (const auto* d = std::get_if<hal::DisplacementTpdo>(&m)) {
        FUZZ_CHECK(n != hal::kNoSlot && table.unpack(static_cast<std::size_t>(n), f, counts),
                   "displacement TPDO not in the table");
        FUZZ_CHECK(si(S::rotor_x) == sc::nm_to_metres(d->x_nm), "x differs");
        FUZZ_CHECK(si(S::rotor_y) == sc::nm_to_metres(d->y_nm), "y differs");
      }
    }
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
