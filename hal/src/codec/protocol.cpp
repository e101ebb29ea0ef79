#include "rigdrive/hal/codec/protocol.hpp"

#include <cmath>
#include <limits>

#include "rigdrive/hal/canopen/cia402.hpp"

namespace rigdrive::hal {

bool valid(const NodeIds& ids) noexcept {
  const uint8_t v[4] = {ids.master, ids.drive, ids.encoder, ids.displacement};
  for (int i = 0; i < 4; ++i) {
    if (!valid_node_id(v[i])) return false;
    for (int j = 0; j < i; ++j) {
      if (v[i] == v[j]) return false;
    }
  }
  return true;
}

namespace scaling {
namespace {
template <typename Int>
Int saturate_round(double v, double lo, double hi) noexcept {
  if (std::isnan(v)) return 0;
  const double r = std::nearbyint(v);
  if (r <= lo) return static_cast<Int>(lo);
  if (r >= hi) return static_cast<Int>(hi);
  return static_cast<Int>(r);
}
}  // namespace

int32_t rad_to_counts(double rad) noexcept {
  if (!std::isfinite(rad)) return 0;
  // Wrap modulo 2^32 counts: reduce in revolutions first so huge angles stay exact enough.
  const double counts = std::nearbyint(rad / kRadPerCount);
  const double m = std::fmod(counts, 4294967296.0);
  const auto u = static_cast<uint32_t>(static_cast<int64_t>(m < 0 ? m + 4294967296.0 : m));
  return static_cast<int32_t>(u);
}
double counts_to_rad(int32_t counts) noexcept {
  return static_cast<double>(counts) * kRadPerCount;
}

int32_t radps_to_counts_per_s(double rad_per_s) noexcept {
  return saturate_round<int32_t>(rad_per_s / kRadPerCount, -kMaxVelocityCountsPerS,
                                 kMaxVelocityCountsPerS);
}
double counts_per_s_to_radps(int32_t counts_per_s) noexcept {
  return static_cast<double>(counts_per_s) * kRadPerCount;
}

int16_t torque_nm_to_permille(double torque_nm) noexcept {
  return torque_nm_to_permille(torque_nm, TorqueScale{});
}
double permille_to_torque_nm(int32_t permille) noexcept {
  return permille_to_torque_nm(permille, TorqueScale{});
}
int16_t torque_nm_to_permille(double torque_nm, const TorqueScale& scale) noexcept {
  return saturate_round<int16_t>(torque_nm / scale.rated_nm * 1000.0, -scale.max_permille,
                                 scale.max_permille);
}
double permille_to_torque_nm(int32_t permille, const TorqueScale& scale) noexcept {
  return static_cast<double>(permille) * scale.rated_nm / 1000.0;
}

int32_t metres_to_nm(double m) noexcept {
  return saturate_round<int32_t>(m / kMetresPerNm, -kMaxDisplacementNm, kMaxDisplacementNm);
}
double nm_to_metres(int32_t nm) noexcept {
  return static_cast<double>(nm) * kMetresPerNm;
}

int64_t unwrap_counts(int64_t previous, int32_t raw) noexcept {
  // Difference modulo 2^32, interpreted as the shortest signed step.
  const auto delta = static_cast<int32_t>(static_cast<uint32_t>(raw) -
                                          static_cast<uint32_t>(static_cast<uint64_t>(previous)));
  return previous + delta;
}
}  // namespace scaling

namespace {
void put_u16(CanFrame& f, int at, uint16_t v) noexcept {
  f.data[at] = static_cast<uint8_t>(v & 0xFF);
  f.data[at + 1] = static_cast<uint8_t>(v >> 8);
}
void put_i16(CanFrame& f, int at, int16_t v) noexcept {
  put_u16(f, at, static_cast<uint16_t>(v));
}
void put_i32(CanFrame& f, int at, int32_t v) noexcept {
  const auto u = static_cast<uint32_t>(v);
  for (int i = 0; i < 4; ++i) f.data[at + i] = static_cast<uint8_t>((u >> (8 * i)) & 0xFF);
}
uint16_t get_u16(const CanFrame& f, int at) noexcept {
  return static_cast<uint16_t>(f.data[at] | (f.data[at + 1] << 8));
}
int16_t get_i16(const CanFrame& f, int at) noexcept {
  return static_cast<int16_t>(get_u16(f, at));
}
int32_t get_i32(const CanFrame& f, int at) noexcept {
  uint32_t u = 0;
  for (int i = 0; i < 4; ++i) u |= static_cast<uint32_t>(f.data[at + i]) << (8 * i);
  return static_cast<int32_t>(u);
}
CanFrame frame(uint32_t id, uint8_t dlc) noexcept {
  CanFrame f;
  f.id = id;
  f.dlc = dlc;
  return f;
}
bool torque_ok(int32_t permille) noexcept {
  return permille >= -scaling::kMaxTorquePermille && permille <= scaling::kMaxTorquePermille;
}
bool velocity_ok(int32_t v) noexcept {
  return v >= -scaling::kMaxVelocityCountsPerS && v <= scaling::kMaxVelocityCountsPerS;
}
bool displacement_ok(int32_t nm) noexcept {
  return nm >= -scaling::kMaxDisplacementNm && nm <= scaling::kMaxDisplacementNm;
}
}  // namespace

std::string_view to_string(DecodeError e) noexcept {
  switch (e) {
    case DecodeError::ok:
      return "ok";
    case DecodeError::unknown_cob_id:
      return "unknown COB-ID";
    case DecodeError::wrong_dlc:
      return "wrong DLC";
    case DecodeError::out_of_range:
      return "value out of range";
  }
  return "unknown";
}

CanFrame encode(const NmtMessage& m) noexcept {
  CanFrame f = frame(kCobNmt, 2);
  f.data[0] = static_cast<uint8_t>(m.command);
  f.data[1] = m.target;
  return f;
}
CanFrame encode(const SyncMessage& m) noexcept {
  CanFrame f = frame(kCobSync, m.counter == 0 ? 0 : 1);
  f.data[0] = m.counter;
  return f;
}
CanFrame encode(const HeartbeatMessage& m) noexcept {
  CanFrame f = frame(cob_heartbeat(m.node), 1);
  f.data[0] = static_cast<uint8_t>(m.state);
  return f;
}
CanFrame encode(const EmcyMessage& m) noexcept {
  CanFrame f = frame(cob_emcy(m.node), 8);
  put_u16(f, 0, m.error_code);
  f.data[2] = m.error_register;
  for (int i = 0; i < 5; ++i) f.data[3 + i] = m.vendor[i];
  return f;
}
CanFrame encode(const DriveRpdo& m, const NodeIds& ids) noexcept {
  CanFrame f = frame(cob_rpdo1(ids.drive), 4);
  put_u16(f, 0, m.controlword);
  put_i16(f, 2, m.target_torque_permille);
  return f;
}
CanFrame encode(const DriveTpdo1& m, const NodeIds& ids) noexcept {
  CanFrame f = frame(cob_tpdo1(ids.drive), 6);
  put_u16(f, 0, m.statusword);
  put_i32(f, 2, m.position_counts);
  return f;
}
CanFrame encode(const DriveTpdo2& m, const NodeIds& ids) noexcept {
  CanFrame f = frame(cob_tpdo2(ids.drive), 6);
  put_i32(f, 0, m.velocity_counts_per_s);
  put_i16(f, 4, m.torque_permille);
  return f;
}
CanFrame encode(const EncoderTpdo& m, const NodeIds& ids) noexcept {
  CanFrame f = frame(cob_tpdo1(ids.encoder), 8);
  put_i32(f, 0, m.position_counts);
  put_i32(f, 4, m.velocity_counts_per_s);
  return f;
}
CanFrame encode(const DisplacementTpdo& m, const NodeIds& ids) noexcept {
  CanFrame f = frame(cob_tpdo1(ids.displacement), 8);
  put_i32(f, 0, m.x_nm);
  put_i32(f, 4, m.y_nm);
  return f;
}

namespace {
bool is_rig_node(const NodeIds& ids, uint32_t node) noexcept {
  // displacement_y too: a second probe node's heartbeat and EMCY (the master ignores a role the
  // rig does not have).
  return node == ids.master || node == ids.drive || node == ids.encoder ||
         node == ids.displacement || node == ids.displacement_y;
}
}  // namespace

DecodeError decode(const CanFrame& f, const NodeIds& ids, Message& out) noexcept {
  if (f.flags & (kFrameExtended | kFrameRtr | kFrameError)) return DecodeError::unknown_cob_id;
  if (f.dlc > 8) return DecodeError::wrong_dlc;
  // A standard frame has an 11-bit id; anything above (a bad driver or test bus) is not ours.
  // Without this, 0x10701 would be masked into the master's heartbeat 0x701 (found by fuzzing).
  if (f.id > kStdIdMask) return DecodeError::unknown_cob_id;
  const uint32_t id = f.id;
  if (id == kCobNmt) {
    if (f.dlc != 2) return DecodeError::wrong_dlc;
    const auto cmd = nmt_command_from_byte(f.data[0]);
    if (!cmd || f.data[1] > 127) return DecodeError::out_of_range;
    out = NmtMessage{*cmd, f.data[1]};
    return DecodeError::ok;
  }
  if (id == kCobSync) {
    if (f.dlc > 1) return DecodeError::wrong_dlc;
    if (f.dlc == 1 && (f.data[0] < 1 || f.data[0] > 240)) return DecodeError::out_of_range;
    out = SyncMessage{f.dlc == 1 ? f.data[0] : uint8_t{0}};
    return DecodeError::ok;
  }
  const uint32_t fn = id & 0x780u;
  const uint32_t node = id & 0x7Fu;
  if (fn == 0x700u && is_rig_node(ids, node)) {
    if (f.dlc != 1) return DecodeError::wrong_dlc;
    const auto st = nmt_state_from_byte(f.data[0]);
    if (!st) return DecodeError::out_of_range;
    out = HeartbeatMessage{static_cast<uint8_t>(node), *st};
    return DecodeError::ok;
  }
  if (fn == 0x080u && is_rig_node(ids, node)) {
    if (f.dlc != 8) return DecodeError::wrong_dlc;
    EmcyMessage m;
    m.node = static_cast<uint8_t>(node);
    m.error_code = get_u16(f, 0);
    m.error_register = f.data[2];
    for (int i = 0; i < 5; ++i) m.vendor[i] = f.data[3 + i];
    out = m;
    return DecodeError::ok;
  }
  if (id == cob_rpdo1(ids.drive)) {
    if (f.dlc != 4) return DecodeError::wrong_dlc;
    DriveRpdo m{get_u16(f, 0), get_i16(f, 2)};
    if (!torque_ok(m.target_torque_permille)) return DecodeError::out_of_range;
    out = m;
    return DecodeError::ok;
  }
  if (id == cob_tpdo1(ids.drive)) {
    if (f.dlc != 6) return DecodeError::wrong_dlc;
    DriveTpdo1 m{get_u16(f, 0), get_i32(f, 2)};
    if (!cia402::state_from_statusword(m.statusword)) return DecodeError::out_of_range;
    out = m;
    return DecodeError::ok;
  }
  if (id == cob_tpdo2(ids.drive)) {
    if (f.dlc != 6) return DecodeError::wrong_dlc;
    DriveTpdo2 m{get_i32(f, 0), get_i16(f, 4)};
    if (!velocity_ok(m.velocity_counts_per_s) || !torque_ok(m.torque_permille)) {
      return DecodeError::out_of_range;
    }
    out = m;
    return DecodeError::ok;
  }
  if (id == cob_tpdo1(ids.encoder)) {
    if (f.dlc != 8) return DecodeError::wrong_dlc;
    EncoderTpdo m{get_i32(f, 0), get_i32(f, 4)};
    if (!velocity_ok(m.velocity_counts_per_s)) return DecodeError::out_of_range;
    out = m;
    return DecodeError::ok;
  }
  if (id == cob_tpdo1(ids.displacement)) {
    if (f.dlc != 8) return DecodeError::wrong_dlc;
    DisplacementTpdo m{get_i32(f, 0), get_i32(f, 4)};
    if (!displacement_ok(m.x_nm) || !displacement_ok(m.y_nm)) return DecodeError::out_of_range;
    out = m;
    return DecodeError::ok;
  }
  return DecodeError::unknown_cob_id;
}

void count(DecodeCounters& c, DecodeError e) noexcept {
  switch (e) {
    case DecodeError::ok:
      ++c.ok;
      break;
    case DecodeError::unknown_cob_id:
      ++c.unknown_cob_id;
      break;
    case DecodeError::wrong_dlc:
      ++c.wrong_dlc;
      break;
    case DecodeError::out_of_range:
      ++c.out_of_range;
      break;
  }
}

DecodeError Codec::decode(const CanFrame& frame_in, Message& out) noexcept {
  const DecodeError e = hal::decode(frame_in, ids_, out);
  count(counters_, e);
  return e;
}

std::size_t master_receive_ids(const NodeIds& ids, uint32_t (&out)[16]) noexcept {
  std::size_t n = 0;
  for (uint8_t node : {ids.drive, ids.encoder, ids.displacement}) {
    out[n++] = cob_heartbeat(node);
    out[n++] = cob_emcy(node);
  }
  out[n++] = cob_tpdo1(ids.drive);
  out[n++] = cob_tpdo2(ids.drive);
  out[n++] = cob_tpdo1(ids.encoder);
  out[n++] = cob_tpdo1(ids.displacement);
  return n;
}

std::size_t nodes_receive_ids(const NodeIds& ids, uint32_t (&out)[16]) noexcept {
  std::size_t n = 0;
  out[n++] = kCobNmt;
  out[n++] = kCobSync;
  out[n++] = cob_rpdo1(ids.drive);
  out[n++] = cob_heartbeat(ids.master);
  return n;
}

}  // namespace rigdrive::hal
