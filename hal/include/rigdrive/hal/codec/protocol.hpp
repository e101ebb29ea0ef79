// The rig bus protocol: node ids, frames, signal scaling and the codec. Every frame and signal is
// described in hal/rig.dbc and docs/can-protocol.md; tests/hal checks that all three agree.
// All multi-byte signals are little-endian (CANopen). Encoders/decoders are pure and noexcept.
#pragma once

#include <cstdint>
#include <string_view>
#include <variant>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

struct NodeIds {
  uint8_t master = 0x01;  // the daemon's own id (its heartbeat is 0x701)
  uint8_t drive = 0x10;
  uint8_t encoder = 0x20;
  uint8_t displacement = 0x30;
  // The second probe node where the probes come as two one-channel devices (the y axis; the
  // signal map's displacement_y role). Not part of the fixed layout.
  uint8_t displacement_y = 0x31;
};
// Ok when the master's, drive's, encoder's and displacement node's ids are valid (1..127) and
// distinct (displacement_y is checked where a rig has that node).
bool valid(const NodeIds& ids) noexcept;

// ---- Scaling (fixed by the protocol; documented in docs/can-protocol.md and rig.dbc) ----------
namespace scaling {
// Positions (drive 0x6064 and stator encoder): counts, 2^20 per revolution, int32 wrapping.
inline constexpr int64_t kCountsPerRev = 1 << 20;
inline constexpr double kRadPerCount = 6.283185307179586476925 / static_cast<double>(kCountsPerRev);
// Velocities (drive 0x606C and stator encoder): counts per second, int32.
// Range accepted by decoders: |v| <= kMaxVelocityCountsPerS (100 rev/s).
inline constexpr int32_t kMaxVelocityCountsPerS = 100 * (1 << 20);
// Torque (0x6071 target, 0x6077 actual): per-mille of the rated torque 0x6076, int16.
inline constexpr double kRatedTorqueNm = 0.01;        // 1 per-mille = 10 uN*m
inline constexpr int16_t kMaxTorquePermille = 10000;  // +-0.1 N*m
// Displacement probes: nanometres, int32; accepted range +-50 mm (probe span).
inline constexpr double kMetresPerNm = 1e-9;
inline constexpr int32_t kMaxDisplacementNm = 50'000'000;

// Round-to-nearest conversions. Positions wrap modulo 2^32 counts (the drive and encoder
// count forever); everything else saturates at the accepted range.
int32_t rad_to_counts(double rad) noexcept;
double counts_to_rad(int32_t counts) noexcept;
int32_t radps_to_counts_per_s(double rad_per_s) noexcept;
double counts_per_s_to_radps(int32_t counts_per_s) noexcept;
int16_t torque_nm_to_permille(double torque_nm) noexcept;
double permille_to_torque_nm(int32_t permille) noexcept;
int32_t metres_to_nm(double m) noexcept;
double nm_to_metres(int32_t nm) noexcept;
// A drive's own torque unit (CiA 402): per-mille of its rated torque 0x6076, at most
// +-max_permille (0x6072). The defaults are the fixed scaling above; a CANopen boot reads the
// drive's values (hal/master/node_boot.hpp) and the loop converts with them.
struct TorqueScale {
  double rated_nm = kRatedTorqueNm;
  int16_t max_permille = kMaxTorquePermille;
};
int16_t torque_nm_to_permille(double torque_nm, const TorqueScale& scale) noexcept;
double permille_to_torque_nm(int32_t permille, const TorqueScale& scale) noexcept;
// Unwraps a wrapping position: the int64 count nearest to previous that is congruent to raw.
int64_t unwrap_counts(int64_t previous, int32_t raw) noexcept;
}  // namespace scaling

// ---- Messages (raw integer fields, exactly what is on the wire) --------------------------------
struct NmtMessage {  // COB 0x000, DLC 2: [command, target node (0 = all)]
  NmtCommand command = NmtCommand::start;
  uint8_t target = kNmtAllNodes;
};
struct SyncMessage {    // COB 0x080, DLC 0 (no counter) or 1 (counter 1..240)
  uint8_t counter = 0;  // 0 = no counter byte
};
inline constexpr int kSyncCounterMax = 240;  // CiA 301 synchronous counter overflow value
struct HeartbeatMessage {                    // COB 0x700+id, DLC 1: NMT state (0 = boot-up)
  uint8_t node = 0;
  NmtState state = NmtState::boot_up;
};
struct EmcyMessage {  // COB 0x080+id, DLC 8: code u16, error register u8, 5 bytes vendor
  uint8_t node = 0;
  uint16_t error_code = 0;
  uint8_t error_register = 0;
  std::array<uint8_t, 5> vendor{};
};
struct DriveRpdo {  // COB 0x200+drive, DLC 4: controlword 0x6040 u16, target torque 0x6071 i16
  uint16_t controlword = 0;
  int16_t target_torque_permille = 0;
};
struct DriveTpdo1 {  // COB 0x180+drive, DLC 6: statusword 0x6041 u16, position actual 0x6064 i32
  uint16_t statusword = 0;
  int32_t position_counts = 0;
};
struct DriveTpdo2 {  // COB 0x280+drive, DLC 6: velocity actual 0x606C i32, torque actual 0x6077 i16
  int32_t velocity_counts_per_s = 0;
  int16_t torque_permille = 0;
};
struct EncoderTpdo {  // COB 0x180+encoder, DLC 8: theta position i32, theta velocity i32
  int32_t position_counts = 0;
  int32_t velocity_counts_per_s = 0;
};
struct DisplacementTpdo {  // COB 0x180+displacement, DLC 8: x i32 nm, y i32 nm
  int32_t x_nm = 0;
  int32_t y_nm = 0;
};

using Message = std::variant<NmtMessage, SyncMessage, HeartbeatMessage, EmcyMessage, DriveRpdo,
                             DriveTpdo1, DriveTpdo2, EncoderTpdo, DisplacementTpdo>;

enum class DecodeError : uint8_t {
  ok,
  unknown_cob_id,  // not a rig frame (or extended / RTR / error frame)
  wrong_dlc,       // length differs from the protocol's
  out_of_range,    // a field outside its documented range (bad NMT command, torque > max, ...)
};
std::string_view to_string(DecodeError e) noexcept;

// ---- Encoders (valid input assumed; out-of-range values are encoded as given) ----------------
CanFrame encode(const NmtMessage& m) noexcept;
CanFrame encode(const SyncMessage& m) noexcept;
CanFrame encode(const HeartbeatMessage& m) noexcept;
CanFrame encode(const EmcyMessage& m) noexcept;
CanFrame encode(const DriveRpdo& m, const NodeIds& ids) noexcept;
CanFrame encode(const DriveTpdo1& m, const NodeIds& ids) noexcept;
CanFrame encode(const DriveTpdo2& m, const NodeIds& ids) noexcept;
CanFrame encode(const EncoderTpdo& m, const NodeIds& ids) noexcept;
CanFrame encode(const DisplacementTpdo& m, const NodeIds& ids) noexcept;

// Pure decode of any rig frame.
DecodeError decode(const CanFrame& frame, const NodeIds& ids, Message& out) noexcept;

struct DecodeCounters {
  uint64_t ok = 0;
  uint64_t unknown_cob_id = 0;
  uint64_t wrong_dlc = 0;
  uint64_t out_of_range = 0;
  uint64_t rejected() const noexcept { return unknown_cob_id + wrong_dlc + out_of_range; }
};
// Counts one decode result (the Codec's and the master's counters).
void count(DecodeCounters& c, DecodeError e) noexcept;

// Decoder with counters, for a receive loop.
class Codec {
 public:
  explicit Codec(NodeIds ids = {}) : ids_(ids) {}
  DecodeError decode(const CanFrame& frame, Message& out) noexcept;
  const DecodeCounters& counters() const noexcept { return counters_; }
  const NodeIds& ids() const noexcept { return ids_; }

 private:
  NodeIds ids_;
  DecodeCounters counters_{};
};

// The COB-IDs a master (daemon) must receive: heartbeats, EMCYs and TPDOs of the three nodes.
// For SocketCanOptions::accept_ids. Returns the count written (<= out capacity 16).
std::size_t master_receive_ids(const NodeIds& ids, uint32_t (&out)[16]) noexcept;
// The COB-IDs the emulated nodes must receive: NMT, SYNC, drive RPDO, master heartbeat.
std::size_t nodes_receive_ids(const NodeIds& ids, uint32_t (&out)[16]) noexcept;

}  // namespace rigdrive::hal
