// The status socket's control methods of rigdrived (the non-RT thread).
#pragma once

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "persist.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/sdo_service.hpp"
#include "rigdrive/daemon/status_server.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::daemon {

// The status socket's control methods: `save` on this thread, arm/disarm/reset posted to the
// RT loop and answered with its acknowledgement, sdo_read/sdo_write through the loop's SDO relay.
class CommandHandler {
 public:
  CommandHandler(RtLoop& loop, Persist& persist, SdoService& sdo, int64_t period_ns)
      : loop_(loop),
        persist_(persist),
        sdo_(sdo),
        ack_timeout_ns_(std::max<int64_t>(1'000'000'000, 50 * period_ns)) {}

  CommandResult operator()(std::string_view method, const nlohmann::json& params,
                           const PeerCredentials& peer) {
    spdlog::info("command {} from pid {} uid {}", method, peer.pid, peer.uid);
    if (method == "save") return save();
    if (method == "sdo_read") return sdo(method, sdo_.read(params));
    if (method == "sdo_write") return sdo(method, sdo_.write(params));
    const std::optional<CommandKind> kind = command_kind(method);
    if (!kind) return CommandResult::fail(status_error::kMethodNotFound, "unknown command");
    return post_and_wait(*kind);
  }

  // SIGTERM/SIGINT: the stop ramp. False when the command ring is full (try again).
  bool post_stop() { return loop_.post(CommandKind::stop, next_seq_++); }

 private:
  static std::optional<CommandKind> command_kind(std::string_view method) {
    if (method == "arm") return CommandKind::arm;
    if (method == "disarm") return CommandKind::disarm;
    if (method == "reset") return CommandKind::reset;
    return std::nullopt;
  }

  static CommandResult sdo(std::string_view method, const SdoReply& r) {
    if (r.kind == SdoReplyKind::ok) {
      spdlog::info("{}: {} {} = {}", method, r.result.value("node", ""),
                   r.result.value("object", ""), r.result.value("hex", ""));
      return CommandResult::ok(r.result);
    }
    spdlog::warn("{}: {}", method, r.message);
    const int code = r.kind == SdoReplyKind::bad_params ? status_error::kInvalidParams
                                                        : status_error::kCommandFailed;
    return CommandResult::fail(code, r.message);
  }

  CommandResult save() {
    if (auto e = persist_.save(loop_)) return CommandResult::fail(status_error::kCommandFailed, *e);
    return CommandResult::ok(
        {{"file", persist_.dir + "/" + kThetaFileName}, {"saves", persist_.saves}});
  }

  CommandResult post_and_wait(CommandKind kind) {
    const uint64_t seq = next_seq_++;
    if (!loop_.post(kind, seq))
      return CommandResult::fail(status_error::kCommandFailed, "command queue full");
    const int64_t until = hal::monotonic_now_ns() + ack_timeout_ns_;
    while (loop_.acked_seq() < seq) {
      if (hal::monotonic_now_ns() > until || loop_.finished())
        return CommandResult::fail(status_error::kCommandFailed, "the RT loop did not answer");
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    const Snapshot s = loop_.snapshot();
    if (loop_.ack_result() == CommandReply::rejected_cause_active)
      return CommandResult::fail(
          status_error::kCommandFailed,
          "reset refused: cause still active (" + fault_names(s.latched) + ")");
    if (loop_.ack_result() == CommandReply::rejected_not_in_fault)
      return CommandResult::fail(status_error::kCommandFailed,
                                 std::string("reset refused: not in FAULT (state ") +
                                     std::string(state_name(s.state)) + ")");
    return CommandResult::ok({{"state", std::string(state_name(s.state))}, {"armed", s.armed}});
  }

  RtLoop& loop_;
  Persist& persist_;
  SdoService& sdo_;
  int64_t ack_timeout_ns_;
  uint64_t next_seq_ = 1;
};

}  // namespace rigdrive::daemon
