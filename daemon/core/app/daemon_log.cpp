#include "daemon_log.hpp"

#include <spdlog/sinks/base_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>

#include "rigdrive/daemon/sd_notify.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::daemon {

namespace {

// Under systemd stderr is the journal stream (JOURNAL_STREAM set): a "<N>" prefix gives each
// line its priority, journald adds the time and the unit.
class JournalStderrSink final : public spdlog::sinks::base_sink<std::mutex> {
 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    spdlog::memory_buf_t line;
    formatter_->format(msg, line);
    std::fprintf(stderr, "<%d>%.*s", syslog_priority_of_spdlog_level(static_cast<int>(msg.level)),
                 static_cast<int>(line.size()), line.data());
  }
  void flush_() override { std::fflush(stderr); }
};

}  // namespace

void setup_logging(bool foreground, const std::string& level) {
  std::shared_ptr<spdlog::logger> logger;
  if (!foreground && std::getenv("JOURNAL_STREAM") != nullptr) {
    logger = std::make_shared<spdlog::logger>("rigdrived", std::make_shared<JournalStderrSink>());
    logger->set_pattern("%v");
  } else {
    logger = spdlog::stderr_color_mt("rigdrived");
  }
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

namespace {

// A node role index of a loop event ("?" for anything else).
std::string_view node_name(uint32_t role_index) {
  return role_index < hal::kNodeRoleCount ? hal::to_string(static_cast<hal::NodeRole>(role_index))
                                          : std::string_view("?");
}

}  // namespace

void log_event(const LoopEvent& e, const RtLoop& loop) {
  switch (e.kind) {
    case LoopEventKind::state_changed: {
      const auto from = state_name(static_cast<State>(e.a));
      const auto to = static_cast<State>(e.b);
      if (to == State::fault) {
        spdlog::error("state {} -> FAULT: {} (torque 0, quick stop)", from, fault_names(e.c));
      } else {
        spdlog::info("state {} -> {}", from, state_name(to));
      }
      break;
    }
    case LoopEventKind::command:
      spdlog::info("command {} handled: {}", command_name(static_cast<CommandKind>(e.a)),
                   reply_text(static_cast<CommandReply>(e.b)));
      break;
    case LoopEventKind::emcy:
      spdlog::warn("EMCY from {} node: code 0x{:04x}", node_name(e.a), e.b);
      break;
    case LoopEventKind::boot_up:
      spdlog::warn("{} node sent boot-up (it (re)started)", node_name(e.a));
      break;
    case LoopEventKind::send_failed:
      spdlog::warn("CAN send of 0x{:03x} failed: {}", e.b,
                   hal::to_string(static_cast<hal::SendResult>(e.a)));
      break;
    case LoopEventKind::receive_error:
      spdlog::error("CAN receive error: {}", std::strerror(static_cast<int>(e.a)));
      break;
  }
  (void)loop;
}

void log_boot(const Config& cfg, hal::BootCause cause, const NodeBootState& st) {
  const int retry_ms = cfg.bus.canopen.boot_retry_ms;
  const std::string retry_note = retry_ms > 0 ? ", or in " + std::to_string(retry_ms) + " ms" : "";
  switch (cause) {
    case hal::BootCause::first:
      if (st.booted) {
        spdlog::info("CANopen {} ({} SDO transfers, {} retries)", st.message, st.sdo_transfers,
                     st.sdo_retries);
      } else {
        spdlog::error("CANopen boot failed: {} (no torque; booted again on its boot-up{})",
                      st.message, retry_note);
      }
      return;
    case hal::BootCause::boot_up:
      if (st.booted) {
        spdlog::info("CANopen re-boot: {}", st.message);
      } else {
        spdlog::error("CANopen re-boot failed: {} (no torque; booted again on its next boot-up{})",
                      st.message, retry_note);
      }
      return;
    case hal::BootCause::retry:
      if (st.booted) {
        spdlog::info("CANopen boot retry: {}", st.message);
      } else {
        spdlog::warn("CANopen boot retry failed: {} (next in {} ms)", st.message, retry_ms);
      }
      return;
  }
}

}  // namespace rigdrive::daemon
