// SDO (CiA 301 §7.2.4): the frame codec of expedited and segmented upload/download for both
// sides, the standard abort codes with their text, the client transfer state machine (pure: the
// caller feeds it frames and the time, it returns the frame to send) and the server state machine
// over an object-access interface. Block transfer is not implemented (a server answers a block
// initiate with abort 0x05040001, "command specifier not valid").
//
// None of this is for the real-time path: the client keeps the uploaded bytes in a std::vector.
// The blocking helpers (SdoChannel) run on the non-RT side, before the loop is RUNNING.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

// Default SDO channel of the predefined connection set.
constexpr uint32_t cob_sdo_tx(uint8_t node) {  // server -> client (0x580 + id)
  return 0x580u + node;
}
constexpr uint32_t cob_sdo_rx(uint8_t node) {  // client -> server (0x600 + id)
  return 0x600u + node;
}

// ---- Abort codes (CiA 301 table 22) ------------------------------------------------------------
namespace sdo_abort {
inline constexpr uint32_t kToggleBit = 0x05030000;
inline constexpr uint32_t kTimeout = 0x05040000;
inline constexpr uint32_t kBadCommand = 0x05040001;
inline constexpr uint32_t kBlockSize = 0x05040002;
inline constexpr uint32_t kBlockSequence = 0x05040003;
inline constexpr uint32_t kBlockCrc = 0x05040004;
inline constexpr uint32_t kOutOfMemory = 0x05040005;
inline constexpr uint32_t kUnsupportedAccess = 0x06010000;
inline constexpr uint32_t kWriteOnly = 0x06010001;
inline constexpr uint32_t kReadOnly = 0x06010002;
inline constexpr uint32_t kNoObject = 0x06020000;
inline constexpr uint32_t kNotMappable = 0x06040041;
inline constexpr uint32_t kPdoLength = 0x06040042;
inline constexpr uint32_t kParameterIncompatible = 0x06040043;
inline constexpr uint32_t kInternalIncompatible = 0x06040047;
inline constexpr uint32_t kHardware = 0x06060000;
inline constexpr uint32_t kTypeLength = 0x06070010;
inline constexpr uint32_t kTypeLengthHigh = 0x06070012;
inline constexpr uint32_t kTypeLengthLow = 0x06070013;
inline constexpr uint32_t kNoSubIndex = 0x06090011;
inline constexpr uint32_t kValueRange = 0x06090030;
inline constexpr uint32_t kValueHigh = 0x06090031;
inline constexpr uint32_t kValueLow = 0x06090032;
inline constexpr uint32_t kMaxBelowMin = 0x06090036;
inline constexpr uint32_t kNoResource = 0x060A0023;
inline constexpr uint32_t kGeneral = 0x08000000;
inline constexpr uint32_t kStore = 0x08000020;
inline constexpr uint32_t kStoreLocal = 0x08000021;
inline constexpr uint32_t kStoreState = 0x08000022;
inline constexpr uint32_t kNoOd = 0x08000023;
inline constexpr uint32_t kNoData = 0x08000024;
}  // namespace sdo_abort

// The standard text of an abort code ("unknown abort code" for any other value).
std::string_view sdo_abort_text(uint32_t code) noexcept;
// Every abort code with a text, in the standard's order (the DBC's value table).
std::vector<uint32_t> sdo_abort_codes();
// "0x06020000 (object does not exist in the object dictionary)".
std::string describe_sdo_abort(uint32_t code);

// The notation of objects in messages, status and `rigdrive sdo`: hex_text(0x10, 2) is "0x10",
// object_text(0x6502, 0) is "0x6502sub0".
std::string hex_text(uint64_t value, int digits);
std::string object_text(uint16_t index, uint8_t sub);

// ---- Frame codec
// --------------------------------------------------------------------------------- One SDO frame,
// either direction. Which fields matter depends on the kind:
//  initiate (download request / upload response): index, sub, expedited, size_indicated, size,
//    and for expedited transfers data[0..length) (length 1..4; 4 when no size is indicated);
//  initiate (upload request / download response): index, sub;
//  segment (download request / upload response): toggle, last, data[0..length) (length 0..7);
//  segment (upload request / download response): toggle;
//  abort: index, sub, abort_code.
enum class SdoKind : uint8_t { initiate, segment, abort };
struct SdoMessage {
  SdoKind kind = SdoKind::initiate;
  bool upload = false;  // the transfer's direction (server -> client data when true)
  uint16_t index = 0;
  uint8_t sub = 0;
  bool expedited = false;
  bool size_indicated = false;
  uint32_t size = 0;  // initiate with size_indicated and !expedited: total bytes
  bool toggle = false;
  bool last = false;
  uint8_t length = 0;
  std::array<uint8_t, 7> data{};
  uint32_t abort_code = 0;
};

enum class SdoDecodeError : uint8_t {
  ok,
  not_sdo,      // wrong COB-ID, RTR, extended or error frame
  wrong_dlc,    // SDO frames are always 8 bytes (CiA 301 §7.2.4.3)
  bad_command,  // unknown or unsupported command specifier (block transfer included)
  bad_length,   // an expedited/segment length the command byte cannot express
};
std::string_view to_string(SdoDecodeError e) noexcept;

// Client -> server request on 0x600 + node, and server -> client response on 0x580 + node.
CanFrame encode_sdo_request(uint8_t node, const SdoMessage& m) noexcept;
CanFrame encode_sdo_response(uint8_t node, const SdoMessage& m) noexcept;
SdoDecodeError decode_sdo_request(uint8_t node, const CanFrame& f, SdoMessage& out) noexcept;
SdoDecodeError decode_sdo_response(uint8_t node, const CanFrame& f, SdoMessage& out) noexcept;

// ---- Client transfer
// -----------------------------------------------------------------------------
enum class SdoStatus : uint8_t {
  idle,
  in_progress,
  done,
  aborted_by_server,  // the server sent an abort (abort_code())
  aborted_by_client,  // we aborted: protocol error / toggle / size / timeout (abort_code())
};
std::string_view to_string(SdoStatus s) noexcept;

// One transfer at a time. start_*() return the first request; on_frame()/on_time() return the
// next frame to send (if any). A timeout (no answer within timeout_ns of the last request) restarts
// the whole transfer once from its initiate request; a second timeout aborts it with 0x05040000
// and returns the abort frame. Every other failure aborts at once (no retry).
class SdoClientTransfer {
 public:
  struct Options {
    int64_t timeout_ns = 100'000'000;  // per request/answer
    int max_retries = 1;               // restarts after a timeout
    std::size_t max_upload_bytes = 65536;
  };
  explicit SdoClientTransfer(uint8_t node) : node_(node) {}
  SdoClientTransfer(uint8_t node, const Options& o) : node_(node), opt_(o) {}

  CanFrame start_upload(uint16_t index, uint8_t sub, int64_t now_ns);
  CanFrame start_download(uint16_t index, uint8_t sub, std::span<const uint8_t> data,
                          int64_t now_ns);
  // A received frame (others than this node's 0x580 + id are ignored: nullopt, status unchanged).
  std::optional<CanFrame> on_frame(const CanFrame& f, int64_t now_ns);
  // Time passing: a timeout restarts once, then aborts.
  std::optional<CanFrame> on_time(int64_t now_ns);

  SdoStatus status() const noexcept { return status_; }
  bool finished() const noexcept {
    return status_ != SdoStatus::in_progress && status_ != SdoStatus::idle;
  }
  uint32_t abort_code() const noexcept { return abort_code_; }
  int retries() const noexcept { return retries_; }
  int64_t deadline_ns() const noexcept { return deadline_ns_; }
  const std::vector<uint8_t>& data() const noexcept { return data_; }  // uploaded bytes
  uint16_t index() const noexcept { return index_; }
  uint8_t sub() const noexcept { return sub_; }
  uint8_t node() const noexcept { return node_; }

 private:
  CanFrame initiate_request() const;
  CanFrame segment_request() const;
  CanFrame abort_with(uint32_t code);
  CanFrame sent(const CanFrame& f, int64_t now_ns);
  std::optional<CanFrame> on_upload(const SdoMessage& m, int64_t now_ns);
  std::optional<CanFrame> on_download(const SdoMessage& m, int64_t now_ns);

  uint8_t node_;
  Options opt_{};
  SdoStatus status_ = SdoStatus::idle;
  bool upload_ = false;
  bool segmented_ = false;  // a segment phase has begun
  bool toggle_ = false;     // toggle of the next segment
  uint16_t index_ = 0;
  uint8_t sub_ = 0;
  uint32_t abort_code_ = 0;
  int retries_ = 0;
  int64_t deadline_ns_ = 0;
  std::vector<uint8_t> data_;  // download: what to send; upload: what came
  std::size_t offset_ = 0;     // download: bytes already sent in segments
  std::size_t last_chunk_ = 0;
  std::optional<uint32_t> expected_size_;  // upload: the size the server indicated
};

// ---- Server
// -------------------------------------------------------------------------------------- What an
// SDO server reads and writes: return 0 or an abort code (sdo_abort::*).
class SdoObjectAccess {
 public:
  virtual ~SdoObjectAccess() = default;
  virtual uint32_t sdo_read(uint16_t index, uint8_t sub, std::vector<uint8_t>& out) = 0;
  virtual uint32_t sdo_write(uint16_t index, uint8_t sub, std::span<const uint8_t> data) = 0;
};

// Expedited and segmented server of one node's default SDO channel. A new initiate request
// always starts over (discards a transfer in progress); a segment out of order, a wrong toggle
// or an unknown command is answered with the standard abort.
class SdoServer {
 public:
  SdoServer(uint8_t node, SdoObjectAccess& od) : node_(node), od_(&od) {}
  // A frame from the bus; returns the response to send, if the frame was for this server.
  std::optional<CanFrame> on_frame(const CanFrame& f);
  void reset() noexcept;  // reset communication: forget any transfer
  uint8_t node() const noexcept { return node_; }

 private:
  CanFrame abort_frame(uint32_t code);
  uint8_t node_;
  SdoObjectAccess* od_;
  enum class Phase : uint8_t { none, download, upload } phase_ = Phase::none;
  uint16_t index_ = 0;
  uint8_t sub_ = 0;
  bool toggle_ = false;
  std::optional<uint32_t> size_;
  std::vector<uint8_t> buf_;
  std::size_t offset_ = 0;
};

// ---- Blocking client over a bus (non-RT)
// ---------------------------------------------------------
struct SdoResult {
  SdoStatus status = SdoStatus::idle;
  uint32_t abort_code = 0;
  int retries = 0;
  std::vector<uint8_t> data;
  bool ok() const noexcept { return status == SdoStatus::done; }
  // "done", or "aborted by server: 0x06020000 (object does not exist ...)".
  std::string describe() const;
};

// One node's SDO channel on a bus. Frames that are not this node's SDO responses are handed to
// `other` (heartbeats, EMCYs ... arriving during a boot), if set. `pump` is called before every
// wait on the bus with the current time (tests run a server on another endpoint of a FakeBus
// through it).
class SdoChannel {
 public:
  SdoChannel(CanBus& bus, uint8_t node, SdoClientTransfer::Options options = {})
      : bus_(&bus), node_(node), opt_(options) {}
  std::function<void(const CanFrame&)> other;
  std::function<void(int64_t)> pump;
  std::function<int64_t()> now;  // defaults to monotonic_now_ns

  SdoResult upload(uint16_t index, uint8_t sub);
  SdoResult download(uint16_t index, uint8_t sub, std::span<const uint8_t> data);
  uint8_t node() const noexcept { return node_; }

 private:
  SdoResult run(SdoClientTransfer& t, CanFrame first);
  int64_t time() const { return now ? now() : monotonic_now_ns(); }
  CanBus* bus_;
  uint8_t node_;
  SdoClientTransfer::Options opt_;
};

// Little-endian helpers for the values SDO carries.
std::vector<uint8_t> le_bytes(uint64_t value, std::size_t size);
std::optional<uint64_t> le_value(std::span<const uint8_t> bytes);  // nullopt if size > 8

}  // namespace rigdrive::hal
