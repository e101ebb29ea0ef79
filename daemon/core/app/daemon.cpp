#include "daemon.hpp"

#include <pthread.h>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>
#include <variant>

#include "embedded_bus.hpp"
#include "rigdrive/control/sampled.hpp"
#include "rigdrive/daemon/canopen_nodes.hpp"
#include "rigdrive/daemon/cli_args.hpp"
#include "rigdrive/daemon/persistence.hpp"
#include "rigdrive/daemon/record.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/daemon/rt_settings.hpp"
#include "rigdrive/daemon/sd_notify.hpp"
#include "rigdrive/daemon/sdo_service.hpp"
#include "rigdrive/daemon/status_json.hpp"
#include "rigdrive/daemon/status_server.hpp"
#include "rigdrive/hal/master.hpp"
#include "rigdrive/hal/rig_layout.hpp"
#include "rigdrive/hal/sdo.hpp"
#include "rigdrive/hal/socketcan_bus.hpp"

namespace rigdrive::daemon {

namespace {

// The one sanctioned piece of global mutable state: the signal that asks us to stop.
volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void on_stop_signal(int sig) {
  g_stop_signal = sig;
}

std::string join_names(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& n : v) s += (s.empty() ? "" : ", ") + n;
  return s;
}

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

// A node role index of a loop event ("?" for anything else).
std::string_view node_name(uint32_t role_index) {
  return role_index < hal::kNodeRoleCount ? hal::to_string(static_cast<hal::NodeRole>(role_index))
                                          : std::string_view("?");
}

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

struct Persist {
  std::string dir;
  std::string controller;
  control::ThetaShape shape;
  nlohmann::json restore = nlohmann::json::object();
  int64_t last_save_unix_s = 0;
  std::string last_error;
  uint64_t saves = 0;
  uint64_t failures = 0;         // failed saves since start
  std::string logged_error;      // the periodic-save error last logged ("" = none outstanding)
  uint64_t failures_logged = 0;  // `failures` at the first failure of the current outage

  nlohmann::json to_json() const {
    return {{"state_dir", dir},        {"file", dir + "/" + kThetaFileName},
            {"restore", restore},      {"saves", saves},
            {"failures", failures},    {"last_save_unix_s", last_save_unix_s},
            {"last_error", last_error}};
  }

  // Saves what the loop hands over. Returns an error text or nullopt.
  std::optional<std::string> save(RtLoop& loop) {
    if (shape.size() == 0) return std::nullopt;  // nothing learned by this controller
    ThetaRecord rec{controller, shape.rules, shape.outputs, {}, {}};
    if (!loop.copy_theta(rec.theta_f, rec.theta_g, 2'000'000'000)) {
      last_error = "the RT loop did not hand over Θ in time";
      ++failures;
      return last_error;
    }
    if (auto err = save_theta(dir, rec)) {
      last_error = *err;
      ++failures;
      return err;
    }
    last_error.clear();
    ++saves;
    last_save_unix_s = static_cast<int64_t>(std::time(nullptr));
    return std::nullopt;
  }

  // A periodic save's outcome for the log: each distinct error once (a full or read-only disk
  // at a short save_interval_s must not flood the journal; status counts every failure), and
  // the recovery once.
  void log_periodic(const std::optional<std::string>& err) {
    if (err) {
      if (*err != logged_error) {
        spdlog::error("saving Θ: {} (repeats are counted in status persistence.failures)", *err);
        if (logged_error.empty()) failures_logged = failures;  // the outage's first failure
        logged_error = *err;
      }
    } else if (!logged_error.empty()) {
      spdlog::info("saving Θ works again after {} failed saves", failures - failures_logged + 1);
      logged_error.clear();
    }
  }
};

}  // namespace

std::optional<std::string> controller_settings_from(const Config& cfg,
                                                    control::ControllerSettings& s) {
  s.rig = cfg.rig;
  for (const auto& [name, value] : cfg.controller.settings) {
    if (auto err = control::apply_setting(s, name, value)) return "settings." + name + ": " + *err;
  }
  s.period_s = static_cast<double>(cfg.loop.period_ns) * 1e-9;
  return std::nullopt;
}

std::optional<std::string> validate_controller_config(const Config& cfg) {
  const auto names = control::controller_names();
  if (std::find(names.begin(), names.end(), cfg.controller.name) == names.end())
    return "name: unknown controller '" + cfg.controller.name + "' (known: " + join_names(names) +
           ")";
  control::ControllerSettings s;
  if (auto err = controller_settings_from(cfg, s)) return err;
  if (!s.loop_check) {
    return "settings.loop_check: the daemon never runs a design its loop check has not passed "
           "(loop_check=false is for offline research only)";
  }
  // Ranges, (38), and the sampled closed loop at this period and delay (control::check_loop).
  if (auto err = control::validate(cfg.controller.name, s)) return "settings: " + *err;
  return std::nullopt;
}

namespace {

// What start-up settles before anything touches the bus: the command line and the configuration.
struct Startup {
  CliArgs args;
  Config cfg;
  plant::BusSimConfig sim;  // bus.sim, checked whatever the interface
};

// Command line and configuration: an exit code when rigdrived is done (help, version,
// --check-config, or 2 on any problem), nullopt when it is to run.
std::optional<int> read_startup(std::span<const char* const> argv, Startup& st) {
  const auto parsed = parse_cli(argv);
  if (const auto* err = std::get_if<CliError>(&parsed)) {
    std::cerr << "rigdrived: " << err->message << "\n" << usage_text();
    return 2;
  }
  st.args = std::get<CliArgs>(parsed);
  const CliArgs& args = st.args;
  if (args.help) {
    std::cout << usage_text();
    return 0;
  }
  if (args.version) {
    std::cout << "rigdrived 0.1.0\n";
    return 0;
  }
  try {
    st.cfg = load_config_file(args.config_path, validate_controller_config);
    apply_overrides(args, st.cfg);
    check_config(st.cfg, validate_controller_config);
  } catch (const ConfigError& e) {
    std::cerr << "rigdrived: config " << args.config_path << ": " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    // Not expected (the loader turns every problem into a ConfigError); never abort on a file.
    std::cerr << "rigdrived: config " << args.config_path << ": cannot be loaded: " << e.what()
              << "\n";
    return 2;
  }
  // bus.sim is checked whatever the interface (a typo must not wait until someone uses it).
  if (auto e = sim_config_from(st.cfg, st.sim)) {
    std::cerr << "rigdrived: config " << args.config_path << ": " << *e << "\n";
    return 2;
  }
  if (args.check_only) {
    // Paths and names from the command line need not be UTF-8: replace, never throw.
    std::cout << to_json(st.cfg).dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n"
              << std::flush;
    control::ControllerSettings s;
    (void)controller_settings_from(st.cfg, s);  // validated above
    std::cerr << "loop check: " << control::check_loop(st.cfg.controller.name, s, true).message
              << "\n";
    return 0;
  }
  return std::nullopt;
}

// Θ restore: the saved values if they fit this controller, else its initial values (said in
// the log and in status persistence.restore).
Persist restore_theta(const Config& cfg, control::Controller& controller) {
  Persist persist;
  persist.dir = cfg.persistence.state_dir;
  persist.controller = cfg.controller.name;
  persist.shape = controller.theta_shape();
  {
    std::error_code ec;
    std::filesystem::create_directories(persist.dir, ec);
    if (ec) spdlog::error("state directory {}: {}", persist.dir, ec.message());
  }
  if (persist.shape.size() == 0) return persist;
  const LoadResult lr =
      load_theta(persist.dir, cfg.controller.name, persist.shape.rules, persist.shape.outputs);
  const char* const kStatus[] = {"loaded", "missing", "incompatible", "corrupt"};
  persist.restore = {{"status", kStatus[static_cast<int>(lr.status)]},
                     {"message", lr.message},
                     {"set_aside", lr.set_aside}};
  if (lr.status == LoadStatus::loaded) {
    const bool ok =
        controller.set_theta_f(lr.record.theta_f) && controller.set_theta_g(lr.record.theta_g);
    if (ok) {
      persist.restore["theta_f_norm"] = controller.theta_f_norm();
      persist.restore["theta_g_norm"] = controller.theta_g_norm();
      spdlog::info("restored Θ from {}/{}: ‖Θ_f‖={:.6g} ‖Θ_g‖={:.6g}", persist.dir, kThetaFileName,
                   controller.theta_f_norm(), controller.theta_g_norm());
    } else {
      controller.reset();
      persist.restore["status"] = "incompatible";
      persist.restore["message"] = "the controller refused the saved values";
      spdlog::warn("saved Θ refused by the controller; starting from the initial values");
    }
  } else if (lr.status == LoadStatus::missing) {
    spdlog::info("no saved Θ in {}: starting from the initial values", persist.dir);
  } else {
    spdlog::warn("saved Θ not used: {}{}; starting from the initial values", lr.message,
                 lr.set_aside.empty() ? "" : " (moved to " + lr.set_aside + ")");
  }
  return persist;
}

// The bus the loop talks over: SocketCAN, or the embedded simulator (its thread started here,
// before the loop).
struct DaemonBus {
  std::unique_ptr<hal::CanBus> socket_bus;
  std::unique_ptr<plant::EmbeddedRig> rig;
  hal::CanBus* bus = nullptr;
};

// nullopt on success, else the error (logged by the caller as critical).
std::optional<std::string> open_bus(const Config& cfg, const plant::BusSimConfig& sim_cfg,
                                    DaemonBus& out) {
  if (cfg.bus.interface == kSimInterface) {
    out.rig = std::make_unique<plant::EmbeddedRig>(sim_cfg);
    const plant::EmbeddedRig::Placement where = rig_placement(cfg);
    const plant::EmbeddedRig::PlacementResult placed = out.rig->start(where);
    out.bus = &out.rig->master_bus();
    spdlog::info(
        "embedded simulator bus: {}, x0 = {}, rig held at x0 until enabled: {}",
        sim_cfg.lockstep ? "lock-step (one period of rig time per SYNC)" : "real time",
        nlohmann::json(std::vector<double>(sim_cfg.x0.data(), sim_cfg.x0.data() + 8)).dump(),
        sim_cfg.hold_until_enabled);
    spdlog::info("embedded simulator thread: SCHED_FIFO {}, CPU {}",
                 where.fifo_priority <= 0 ? "not asked"
                 : placed.fifo_applied    ? std::to_string(where.fifo_priority)
                                          : std::to_string(where.fifo_priority) + " refused",
                 where.cpu < 0        ? "any"
                 : placed.cpu_applied ? std::to_string(where.cpu)
                                      : std::to_string(where.cpu) + " refused");
    return std::nullopt;
  }
  hal::SocketCanOptions bo;
  bo.interface = cfg.bus.interface;
  hal::NodeIds ids;
  ids.drive = static_cast<uint8_t>(cfg.bus.drive_node);
  ids.encoder = static_cast<uint8_t>(cfg.bus.encoder_node);
  ids.displacement = static_cast<uint8_t>(cfg.bus.displacement_node);
  uint32_t accept[16];
  const std::size_t n = hal::master_receive_ids(ids, accept);
  bo.accept_ids.assign(accept, accept + n);
  // The SDO answers of the boot and of commissioning (`rigdrive sdo`), whatever bus.canopen.boot.
  for (const hal::NodeRole r : hal::kNodeRoles) {
    bo.accept_ids.push_back(hal::cob_sdo_tx(hal::node_id(ids, r)));
  }
  std::string err;
  out.socket_bus = hal::SocketCanBus::open(bo, &err);
  if (!out.socket_bus) return err;
  out.bus = out.socket_bus.get();
  return std::nullopt;
}

// The boot of each node as bus.canopen configures it (hal/master.hpp).
std::array<hal::NodeBootConfig, kNodeCount> boot_configs(const Config& cfg) {
  const CanopenConfig& co = cfg.bus.canopen;
  const int ids[3] = {cfg.bus.drive_node, cfg.bus.encoder_node, cfg.bus.displacement_node};
  std::array<hal::NodeBootConfig, kNodeCount> out{};
  auto u32 = [](const std::optional<int64_t>& v) {
    return v ? std::optional<uint32_t>(static_cast<uint32_t>(*v)) : std::nullopt;
  };
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const CanopenNodeConfig& n = co.nodes[hal::index(r)];
    hal::NodeBootConfig& b = out[hal::index(r)];
    b.role = r;
    b.node_id = static_cast<uint8_t>(ids[hal::index(r)]);
    b.device_type = u32(n.device_type);
    b.vendor_id = u32(n.vendor_id);
    b.product_code = u32(n.product_code);
    b.revision = u32(n.revision);
    b.heartbeat_producer_ms = static_cast<uint16_t>(co.heartbeat_producer_ms);
    b.heartbeat_consumer_ms = static_cast<uint16_t>(co.heartbeat_consumer_ms);
    b.loop_period_ns = cfg.loop.period_ns;
    b.boot_up_timeout_ns = int64_t{co.boot_timeout_ms} * 1'000'000;
    b.sdo.timeout_ns = int64_t{co.sdo_timeout_ms} * 1'000'000;
  }
  return out;
}

// bus.canopen.boot: the drive's torque unit as each of its boots reads it (0x6076 rated torque,
// 0x6072 max torque; hal::BootService::LoopSide::accept_drive, on the boot service's thread).
// The loop converts torque with it from its next cycle on: the unit follows the drive, also a
// drive swapped for another model. A unit under which the rig's torque_limit_nm is more than the
// drive takes is refused: that boot fails with the message, and the drive gets no torque.
std::optional<std::string> accept_drive_unit(const Config& cfg, RtLoop& loop,
                                             const hal::BootResult& res, hal::BootResult& last) {
  if (res.max_torque_permille == 0) return "0x6072 max torque is 0";
  const double rated_nm = static_cast<double>(res.rated_torque_mnm) * 1e-3;
  const int max_permille = std::min<int>(res.max_torque_permille, 32767);
  const double drive_max_nm = rated_nm * max_permille / 1000.0;
  if (cfg.limits.torque_max_nm > drive_max_nm * (1.0 + 1e-9)) {
    return "rig torque_limit_nm " + std::to_string(cfg.limits.torque_max_nm) +
           " N m exceeds what the drive takes (0x6076 " + std::to_string(res.rated_torque_mnm) +
           " mN m x 0x6072 " + std::to_string(res.max_torque_permille) +
           " per mille = " + std::to_string(drive_max_nm) + " N m): lower the limit";
  }
  loop.post_drive_torque_unit(res.rated_torque_mnm, static_cast<uint16_t>(max_permille));
  if (res.rated_torque_mnm != last.rated_torque_mnm ||
      res.max_torque_permille != last.max_torque_permille) {
    spdlog::info("drive torque unit: 0x6076 = {} mN m, 0x6072 = {} per mille", res.rated_torque_mnm,
                 res.max_torque_permille);
  }
  last = res;
  return std::nullopt;
}

// What `rigdrive sdo` needs: the nodes' ids, their EDS files (types and names of objects; loaded
// again here, --check-config and the start already checked them) and the request timeout.
SdoServiceConfig sdo_service_config(const Config& cfg) {
  SdoServiceConfig c;
  c.ids.drive = static_cast<uint8_t>(cfg.bus.drive_node);
  c.ids.encoder = static_cast<uint8_t>(cfg.bus.encoder_node);
  c.ids.displacement = static_cast<uint8_t>(cfg.bus.displacement_node);
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const std::string path = eds_path(cfg.bus.canopen, hal::index(r));
    if (path.empty()) continue;
    hal::EdsResult res = hal::load_eds(path, hal::node_id(c.ids, r));
    if (auto* eds = std::get_if<hal::Eds>(&res)) {
      c.eds[hal::index(r)] = std::move(*eds);
    } else {
      spdlog::warn("rigdrive sdo: {} EDS not used: {}", hal::to_string(r),
                   std::get<hal::EdsError>(res).describe());
    }
  }
  c.request_timeout_ns =
      int64_t{cfg.bus.canopen.sdo_timeout_ms} * 1'000'000 + 2 * cfg.loop.period_ns;
  return c;
}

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

// --record: the ring the RT thread fills and the file the non-RT thread writes.
struct Recording {
  std::unique_ptr<RecordRing> ring;
  RecordWriter writer;
  bool error_logged = false;

  void drain() {
    if (!ring) return;
    (void)writer.drain(*ring);
    if (writer.failed() && !error_logged) {
      spdlog::error("--record: {} (recording stopped, the loop goes on)", writer.error());
      error_logged = true;
    }
  }
};

// A boot by the boot service (its thread): what the operator reads in the journal.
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

// Supervision on the non-RT thread until the loop finishes: the status socket, the loop's
// events, the stop signal, the systemd watchdog and status line, periodic Θ saves.
// stop_after_cycles > 0 (--latency-test): the stop ramp is started once the loop has run that
// many cycles, as SIGTERM would.
void supervise(const Config& cfg, const ServiceNotifier& notifier, RtLoop& loop,
               StatusServer& server, CommandHandler& commands, Persist& persist,
               const plant::EmbeddedRig* rig, Recording& recording, hal::BootService* canopen,
               uint64_t stop_after_cycles) {
  const std::optional<uint64_t> watchdog_usec = watchdog_usec_from_environment();
  auto last_ping = std::chrono::steady_clock::now();
  auto last_status = last_ping;
  auto last_save = last_ping;
  uint64_t cycles_at_ping = loop.timing().cycles.load();
  uint64_t missed_at_ping = loop.timing().missed_periods.load();
  bool stop_posted = false;
  bool rig_failure_logged = false;

  while (!loop.finished()) {
    if (rig && rig->failed() && !rig_failure_logged) {
      spdlog::error("embedded simulator stopped: {}", rig->error());
      rig_failure_logged = true;
    }
    // Clients wake it at once (poll on their sockets) and subscriptions shorten the wait; the
    // rest (the loop's events, the record ring's 2 s, the watchdog) is fine at 20 Hz, and every
    // wake-up of this thread costs a context switch on the rig's controller.
    constexpr int kIdlePollMs = 50;
    server.poll_once(kIdlePollMs);
    while (auto e = loop.pop_event()) {
      log_event(*e, loop);
      // A node's boot-up (it rebooted or came back): the boot service boots it again (CiA 302)
      // on its own thread; this one goes on serving the socket.
      if (canopen) (void)forward_boot_up(*canopen, *e);
    }
    recording.drain();
    const auto now = std::chrono::steady_clock::now();
    if (stop_after_cycles > 0 && !stop_posted &&
        loop.timing().cycles.load(std::memory_order_relaxed) >= stop_after_cycles) {
      spdlog::info("--latency-test: {} cycles done, stopping", stop_after_cycles);
      stop_posted = commands.post_stop();
    }
    if (g_stop_signal != 0 && !stop_posted) {
      spdlog::info("signal {}: ramping torque to 0, disabling the drive", int{g_stop_signal});
      stop_posted = commands.post_stop();
      notifier.notify("STOPPING=1");
    }
    // WATCHDOG=1 only while the loop cycles and meets its deadlines.
    if (watchdog_usec && now - last_ping >= std::chrono::microseconds(*watchdog_usec / 3)) {
      const uint64_t c = loop.timing().cycles.load();
      const uint64_t m = loop.timing().missed_periods.load();
      if (c > cycles_at_ping &&
          m - missed_at_ping <= static_cast<uint64_t>(cfg.faults.overrun_limit))
        notifier.notify("WATCHDOG=1");
      cycles_at_ping = c;
      missed_at_ping = m;
      last_ping = now;
    }
    if (notifier.enabled() && now - last_status >= std::chrono::seconds(1)) {
      notifier.notify("STATUS=" + status_line(loop.snapshot(), cfg.rig.lateral));
      last_status = now;
    }
    if (cfg.persistence.save_interval_s > 0 &&
        now - last_save >= std::chrono::duration<double>(cfg.persistence.save_interval_s)) {
      persist.log_periodic(persist.save(loop));
      last_save = now;
    }
  }
}

// --latency-test: the loop's timing with every histogram bin, the period and the RT settings.
nlohmann::json latency_json(const Config& cfg, const RtLoop& loop) {
  const LoopTiming& t = loop.timing();
  return {{"period_us", cfg.loop.period_ns / 1000},
          {"rt", rt_report_to_json(cfg.rt, loop.rt_report())},
          {"cycles", t.cycles.load(std::memory_order_relaxed)},
          {"overruns", t.overruns.load(std::memory_order_relaxed)},
          {"missed_periods", t.missed_periods.load(std::memory_order_relaxed)},
          {"wakeup_latency", histogram_to_json(t.wakeup_latency, true)},
          {"compute", histogram_to_json(t.compute, true)},
          {"sync_to_rpdo", histogram_to_json(t.sync_to_rpdo, true)},
          {"samples_to_rpdo", histogram_to_json(t.samples_to_rpdo, true)},
          {"cycle_to_rpdo", histogram_to_json(t.cycle_to_rpdo, true)}};
}

// After the loop stopped: the run metrics file, the last Θ save. The exit code.
int shut_down(const Startup& st, RtLoop& loop, Persist& persist,
              const control::Controller& controller, Recording& recording) {
  while (auto e = loop.pop_event()) log_event(*e, loop);
  const Snapshot last = loop.snapshot();
  int rc = 0;
  if (recording.ring) {
    recording.drain();
    const bool closed = recording.writer.close();
    if (!closed || recording.writer.failed()) {
      spdlog::error("--record: {}", recording.writer.error());
      rc = 1;
    }
    if (loop.record_dropped() > 0) {
      spdlog::error("--record: {} cycle(s) dropped (the writer fell behind)",
                    loop.record_dropped());
      rc = 1;
    }
    spdlog::info("--record: {} rows written to {}", recording.writer.rows(), *st.args.record);
  }
  if (st.args.latency_test_cycles) std::cout << latency_json(st.cfg, loop).dump() << std::endl;
  if (st.args.metrics_json) {
    std::ofstream mf(*st.args.metrics_json);
    mf << run_metrics(last, st.cfg.loop.period_ns).dump(2) << "\n";
    mf.close();
    if (!mf) {
      spdlog::error("cannot write --metrics-json {}", *st.args.metrics_json);
      rc = 1;
    } else {
      spdlog::info("run metrics written to {}", *st.args.metrics_json);
    }
  }
  if (auto e = persist.save(loop)) {
    spdlog::error("saving Θ at shutdown: {}", *e);
    rc = 1;
  } else if (persist.shape.size() > 0) {
    spdlog::info("Θ saved to {}/{} (‖Θ_f‖={:.6g} ‖Θ_g‖={:.6g})", persist.dir, kThetaFileName,
                 controller.theta_f_norm(), controller.theta_g_norm());
  }
  spdlog::info("stopped: {}; metrics {}", status_line(last, st.cfg.rig.lateral),
               run_metrics(last, st.cfg.loop.period_ns).dump());
  return rc;
}

}  // namespace

int run_daemon(std::span<const char* const> argv) {
  // Before any thread exists (docs/performance.md: most of the locked RSS was 8 MiB stacks).
  if (const int rc = set_default_thread_stack(kThreadStackBytes); rc != 0)
    std::cerr << "rigdrived: cannot set the threads' stack size: " << std::strerror(rc) << "\n";
  Startup st;
  if (const auto rc = read_startup(argv, st)) return *rc;
  const Config& cfg = st.cfg;

  setup_logging(st.args.foreground, cfg.log_level);
  spdlog::info("rigdrived starting: bus {}, period {} us, controller {}, state dir {}",
               cfg.bus.interface, cfg.loop.period_ns / 1000, cfg.controller.name,
               cfg.persistence.state_dir);

  // ---- controller and restored Θ ----
  control::ControllerSettings settings;
  (void)controller_settings_from(cfg, settings);  // validated above
  std::string err;
  auto controller = control::make_controller(cfg.controller.name, settings, &err);
  if (!controller) {
    spdlog::critical("controller: {}", err);
    return 2;
  }
  Persist persist = restore_theta(cfg, *controller);

  // ---- bus ----
  DaemonBus bus;
  if (auto e = open_bus(cfg, st.sim, bus)) {
    spdlog::critical("CAN bus: {}", *e);
    return 1;
  }
  RtLoopParams loop_params = rt_loop_params(cfg);
  // bus.canopen.boot: the nodes are booted by the boot service once the loop runs (below).
  std::unique_ptr<hal::BootService> canopen;
  if (cfg.bus.canopen.boot) canopen = std::make_unique<hal::BootService>(boot_configs(cfg));

  // ---- RT settings (process part), loop, status socket ----
  RtLoop loop(loop_params, *bus.bus, *controller);
  // Not booted until the boot service has booted them: no NMT start, no torque before.
  if (canopen) {
    for (const hal::NodeRole r : hal::kNodeRoles) {
      if (node_roles(cfg).has(r)) loop.set_node_booted(r, false);
    }
  }
  Recording recording;
  if (st.args.record) {
    recording.ring = std::make_unique<RecordRing>();
    if (!recording.writer.open(*st.args.record)) {
      spdlog::critical("--record: {}", recording.writer.error());
      return 2;
    }
    loop.set_record_ring(recording.ring.get());
  }
  apply_memory_settings(cfg.rt, loop.rt_report_mut());

  StatusServerOptions so;
  so.socket_path = cfg.status.socket_path;
  so.max_clients = static_cast<std::size_t>(cfg.status.max_clients);
  std::string group_error;
  if (const auto gid = lookup_group_id(cfg.status.control_group, &group_error)) {
    so.control_gid = *gid;
  } else {
    spdlog::warn("control {}: only root may arm/disarm/reset/save", group_error);
  }
  StatusServer server(so);
  const nlohmann::json config_json = to_json(cfg);
  auto context = [&] {
    StatusContext c;
    c.interface = cfg.bus.interface;
    c.controller = cfg.controller.name;
    c.period_ns = cfg.loop.period_ns;
    c.now_ns = hal::monotonic_now_ns();
    c.rt = rt_report_to_json(cfg.rt, loop.rt_report());
    c.persistence = persist.to_json();
    if (canopen) c.canopen = canopen_status_json(*canopen, node_roles(cfg));
    c.nodes = node_roles(cfg);
    return c;
  };
  server.set_status_provider(
      [&] { return status_json(loop.snapshot(), loop.timing(), context()); });
  server.set_config_provider([&] { return config_json; });
  SdoService sdo(loop, sdo_service_config(cfg));
  CommandHandler commands(loop, persist, sdo, cfg.loop.period_ns);
  server.set_command_handler(
      [&commands](std::string_view method, const nlohmann::json& params,
                  const PeerCredentials& peer) { return commands(method, params, peer); });
  try {
    server.start();
  } catch (const std::exception& e) {
    spdlog::critical("status socket: {}", e.what());
    return 1;
  }
  spdlog::info("status socket {}", cfg.status.socket_path);

  std::signal(SIGTERM, on_stop_signal);
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGPIPE, SIG_IGN);

  std::thread rt([&] {
    (void)pthread_setname_np(pthread_self(), "rd-rt");  // top -H, /proc/PID/task/*/comm
    loop.run();
  });
  // READY=1 once the loop has run its first cycles.
  for (int i = 0; i < 2000 && loop.timing().cycles.load() < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const std::string rt_fail = describe_failures(cfg.rt, loop.rt_report());
  if (!rt_fail.empty())
    spdlog::warn("real-time settings: {}", rt_fail);
  else
    spdlog::info("real-time settings applied");
  const ServiceNotifier notifier = ServiceNotifier::from_environment();
  if (!notifier.setup_error().empty()) spdlog::warn("{}", notifier.setup_error());
  notifier.notify("READY=1");
  spdlog::info("loop running");
  // The first boot of every node, through the running loop (it waits in WAIT_NODES, no torque),
  // on the boot service's thread: the status socket answers meanwhile (status "canopen").
  hal::BootResult drive_unit{};
  if (canopen) {
    hal::BootService::LoopSide side =
        loop_side(loop, int64_t{cfg.bus.canopen.boot_retry_ms} * 1'000'000,
                  [&cfg](hal::NodeRole, hal::BootCause cause, const NodeBootState& node) {
                    log_boot(cfg, cause, node);
                  });
    side.accept_drive = [&cfg, &loop, &drive_unit](const hal::BootResult& r) {
      return accept_drive_unit(cfg, loop, r, drive_unit);
    };
    canopen->start(std::move(side));
    for (const hal::NodeRole r : hal::kNodeRoles) {
      if (node_roles(cfg).has(r)) canopen->request_boot(r);  // an absent role is never booted
    }
  }

  supervise(cfg, notifier, loop, server, commands, persist, bus.rig.get(), recording, canopen.get(),
            static_cast<uint64_t>(st.args.latency_test_cycles.value_or(0)));
  rt.join();
  if (canopen) canopen->stop();  // its boot, if one runs, sees the loop gone and times out
  if (bus.rig) bus.rig->stop();  // after the loop: nobody waits on the simulator any more
  return shut_down(st, loop, persist, *controller, recording);
}

}  // namespace rigdrive::daemon
