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

#include "command_handler.hpp"
#include "daemon_bus.hpp"
#include "daemon_log.hpp"
#include "embedded_bus.hpp"
#include "persist.hpp"
#include "recording.hpp"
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
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/master/node_boot.hpp"
#include "rigdrive/hal/transport/socketcan_bus.hpp"
#include "startup.hpp"

namespace rigdrive::daemon {

namespace {

// The one sanctioned piece of global mutable state: the signal that asks us to stop.
volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void on_stop_signal(int sig) {
  g_stop_signal = sig;
}

// bus.canopen.boot: the drive's torque unit as each of its boots reads it (0x6076 rated torque,
// 0x6072 max torque; hal::BootService::LoopSide::accept_drive, on the boot service's thread).
// The loop converts torque with it from its next cycle on: the unit follows the drive, also a
// drive swapped for another model. A unit under which the rig's torque_limit_nm is more than the
// drive takes is refused: that boot fails with the message, and the drive gets no torque.
std::optional<std::string> accept_drive_unit(const Config& cfg, RtLoop& loop,
                                             const hal::BootResult& res, hal::BootResult& last) {
  if (auto problem = drive_unit_problem(cfg, res)) return problem;
  loop.post_drive_torque_unit(res.rated_torque_mnm,
                              static_cast<uint16_t>(std::min<int>(res.max_torque_permille, 32767)));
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
  c.ids = node_ids(cfg);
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
      notifier.notify("STATUS=" + status_line(loop.snapshot(), node_roles(cfg)));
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
  spdlog::info("stopped: {}; metrics {}", status_line(last, node_roles(st.cfg)),
               run_metrics(last, st.cfg.loop.period_ns).dump());
  return rc;
}

// Not booted until the boot service has booted them: no NMT start, no torque before.
void mark_unbooted(const Config& cfg, RtLoop& loop) {
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (node_roles(cfg).has(r)) loop.set_node_booted(r, false);
  }
}

// --record FILE: the ring the loop fills and the file it is written to.
bool open_recording(const CliArgs& args, RtLoop& loop, Recording& recording) {
  if (!args.record) return true;
  recording.ring = std::make_unique<RecordRing>();
  if (!recording.writer.open(*args.record)) {
    spdlog::critical("--record: {}", recording.writer.error());
    return false;
  }
  loop.set_record_ring(recording.ring.get());
  return true;
}

StatusServerOptions status_options(const Config& cfg) {
  StatusServerOptions so;
  so.socket_path = cfg.status.socket_path;
  so.max_clients = static_cast<std::size_t>(cfg.status.max_clients);
  std::string group_error;
  if (const auto gid = lookup_group_id(cfg.status.control_group, &group_error)) {
    so.control_gid = *gid;
  } else {
    spdlog::warn("control {}: only root may arm/disarm/reset/save", group_error);
  }
  return so;
}

// The status socket: what it reports (status, config) and its control methods. False (logged)
// when the socket cannot be bound.
bool serve_status(StatusServer& server, const Config& cfg, RtLoop& loop, const Persist& persist,
                  const hal::BootService* canopen, CommandHandler& commands) {
  auto context = [&cfg, &loop, &persist, canopen] {
    StatusContext c;
    c.interface = cfg.bus.interface;
    if (cfg.bus.interface != kSimInterface) {
      c.bus_bitrate_bit_s = cfg.bus.bitrate_bit_s;
      c.bus_load_worst_case = worst_case_bus_load(cfg).load;
    }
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
      [&loop, context] { return status_json(loop.snapshot(), loop.timing(), context()); });
  server.set_config_provider([config_json = to_json(cfg)] { return config_json; });
  server.set_command_handler(
      [&commands](std::string_view method, const nlohmann::json& params,
                  const PeerCredentials& peer) { return commands(method, params, peer); });
  try {
    server.start();
  } catch (const std::exception& e) {
    spdlog::critical("status socket: {}", e.what());
    return false;
  }
  spdlog::info("status socket {}", cfg.status.socket_path);
  return true;
}

// Waits for the loop's first cycles, reports the RT settings, and says READY=1.
ServiceNotifier announce_ready(const Config& cfg, const RtLoop& loop) {
  for (int i = 0; i < 2000 && loop.timing().cycles.load() < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const std::string rt_fail = describe_failures(cfg.rt, loop.rt_report());
  if (!rt_fail.empty())
    spdlog::warn("real-time settings: {}", rt_fail);
  else
    spdlog::info("real-time settings applied");
  ServiceNotifier notifier = ServiceNotifier::from_environment();
  if (!notifier.setup_error().empty()) spdlog::warn("{}", notifier.setup_error());
  notifier.notify("READY=1");
  spdlog::info("loop running");
  return notifier;
}

// The first boot of every node of the rig, through the running loop (it waits in WAIT_NODES, no
// torque), on the boot service's thread: the status socket answers meanwhile (status "canopen").
// drive_unit: the drive's unit as its last boot read it (outlives the service).
void start_boots(const Config& cfg, RtLoop& loop, hal::BootService& canopen,
                 hal::BootResult& drive_unit) {
  hal::BootService::LoopSide side =
      loop_side(loop, int64_t{cfg.bus.canopen.boot_retry_ms} * 1'000'000,
                [&cfg](hal::NodeRole, hal::BootCause cause, const NodeBootState& node) {
                  log_boot(cfg, cause, node);
                });
  side.accept_drive = [&cfg, &loop, &drive_unit](const hal::BootResult& r) {
    return accept_drive_unit(cfg, loop, r, drive_unit);
  };
  canopen.start(std::move(side));
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (node_roles(cfg).has(r)) canopen.request_boot(r);  // an absent role is never booted
  }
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
  if (cfg.loop.lockstep)
    spdlog::warn(
        "loop.lockstep: no period is skipped and samples are waited for (a simulator "
        "in lock-step only, never a rig)");

  // ---- controller and restored Θ, bus, boot service ----
  control::ControllerSettings settings;
  (void)controller_settings_from(cfg, settings);  // validated above
  std::string err;
  auto controller = control::make_controller(cfg.controller.name, settings, &err);
  if (!controller) {
    spdlog::critical("controller: {}", err);
    return 2;
  }
  Persist persist = restore_theta(cfg, *controller);
  DaemonBus bus;
  if (auto e = open_bus(cfg, st.sim, bus)) {
    spdlog::critical("CAN bus: {}", *e);
    return 1;
  }
  // bus.canopen.boot: the nodes are booted by the boot service once the loop runs (below).
  std::unique_ptr<hal::BootService> canopen;
  if (cfg.bus.canopen.boot) canopen = std::make_unique<hal::BootService>(boot_configs(cfg));

  // ---- loop, recording, RT settings (process part), status socket ----
  RtLoop loop(rt_loop_params(cfg), *bus.bus, *controller);
  if (canopen) mark_unbooted(cfg, loop);
  Recording recording;
  if (!open_recording(st.args, loop, recording)) return 2;
  apply_memory_settings(cfg.rt, loop.rt_report_mut());
  StatusServer server(status_options(cfg));
  SdoService sdo(loop, sdo_service_config(cfg));
  CommandHandler commands(loop, persist, sdo, cfg.loop.period_ns);
  if (!serve_status(server, cfg, loop, persist, canopen.get(), commands)) return 1;

  // ---- run: the RT thread, READY, the boots, supervision until the loop stops ----
  std::signal(SIGTERM, on_stop_signal);
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGPIPE, SIG_IGN);
  std::thread rt([&loop] {
    (void)pthread_setname_np(pthread_self(), "rd-rt");  // top -H, /proc/PID/task/*/comm
    loop.run();
  });
  const ServiceNotifier notifier = announce_ready(cfg, loop);
  hal::BootResult drive_unit{};
  if (canopen) start_boots(cfg, loop, *canopen, drive_unit);
  supervise(cfg, notifier, loop, server, commands, persist, bus.rig.get(), recording, canopen.get(),
            static_cast<uint64_t>(st.args.latency_test_cycles.value_or(0)));
  rt.join();
  if (canopen) canopen->stop();  // its boot, if one runs, sees the loop gone and times out
  if (bus.rig) bus.rig->stop();  // after the loop: nobody waits on the simulator any more
  return shut_down(st, loop, persist, *controller, recording);
}

}  // namespace rigdrive::daemon
