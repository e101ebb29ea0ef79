// Commissioning by SDO while rigdrived runs: the status socket's sdo_read / sdo_write
// (`rigdrive sdo read|write NODE INDEX SUB [VALUE]`). Non-RT: runs on the daemon's main thread,
// blocks it for the transfer (at most two request timeouts per request) and allocates.
//
// How the transfer gets the bus: the RT thread keeps it. The client state machine
// (hal::SdoClientTransfer) runs here and hands each request frame to the loop's SDO relay
// (RtLoop::post_sdo_request); the loop sends it at the end of its next cycle and hands the
// node's answers (0x580 + id) back. The loop never waits for any of it, and drops a relayed
// request once it is RUNNING or STOPPING (the transfer then fails as refused). Why not a pause
// of the loop: the buses are single-producer/single-consumer on the master side (the in-process
// bus's rings, one SocketCAN reader), and a paused loop would stop SYNC, its heartbeat and the
// node supervision. Why not a frame exchange in the RT thread: the SDO client allocates.
// docs/daemon.md, "Commissioning by SDO".
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/sdo_params.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"

namespace rigdrive::daemon {

struct SdoServiceConfig {
  hal::NodeIds ids;
  // Each role's EDS (types and names of its objects); nullopt: none configured.
  std::array<std::optional<hal::Eds>, kNodeCount> eds;
  // Per request, answer included: bus.canopen.sdo_timeout_ms plus two loop periods (the relay
  // sends a request at the end of the next cycle, the answer is read in the one after).
  int64_t request_timeout_ns = 100'000'000;
};

enum class SdoReplyKind : uint8_t {
  ok,
  bad_params,  // the request is wrong (the CLI exits 2)
  refused,     // RUNNING / STOPPING, the loop entered it during the transfer, or a boot runs
  failed,      // abort by the node or by us (timeout ...), the loop is not running
};

struct SdoReply {
  SdoReplyKind kind = SdoReplyKind::ok;
  std::string message;  // when not ok: names node, object and abort code
  nlohmann::json result = nlohmann::json::object();
};

// The reply of one relayed transfer.
struct RelayedTransfer {
  hal::SdoResult result;
  bool refused = false;       // the loop dropped a request (RUNNING / STOPPING)
  bool loop_stopped = false;  // the loop ended during the transfer
  bool busy = false;          // another client (a node's boot) holds the relay: nothing sent
};

// Runs transfer t (first = its initiate request) through the loop's relay until it finishes.
// Blocking (polls every 200 µs); bounded by the transfer's timeouts. It does not wait for the
// relay: while a boot holds it, the transfer is not started (busy).
RelayedTransfer run_relayed_transfer(RtLoop& loop, hal::SdoClientTransfer& t,
                                     const hal::CanFrame& first);

// The value type of an EDS data type (nullopt: none the tool can show).
std::optional<SdoValueType> sdo_value_type_of(hal::DataType t) noexcept;

class SdoService {
 public:
  SdoService(RtLoop& loop, SdoServiceConfig config) : loop_(loop), cfg_(std::move(config)) {}
  SdoReply read(const nlohmann::json& params);
  SdoReply write(const nlohmann::json& params);

 private:
  struct Target {
    hal::NodeRole role = hal::NodeRole::drive;
    uint8_t id = 0;
    const hal::Eds* eds = nullptr;
    const hal::EdsEntry* entry = nullptr;  // the object in the EDS, if there
  };
  struct Prepared;
  std::optional<SdoReply> prepare(const nlohmann::json& params, bool write, Prepared& out) const;
  std::optional<SdoReply> refuse_if_controlling(const char* verb) const;
  SdoReply finish(const Prepared& p, const char* verb, const RelayedTransfer& t) const;

  RtLoop& loop_;
  SdoServiceConfig cfg_;
};

}  // namespace rigdrive::daemon
