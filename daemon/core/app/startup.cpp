#include "startup.hpp"

#include <algorithm>
#include <iostream>
#include <variant>

#include "daemon.hpp"
#include "embedded_bus.hpp"
#include "rigdrive/control/sampled.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"

namespace rigdrive::daemon {

namespace {
std::string join_names(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& n : v) s += (s.empty() ? "" : ", ") + n;
  return s;
}
}  // namespace

std::optional<std::string> validate_controller_config(const Config& cfg) {
  const auto names = control::controller_names();
  if (std::find(names.begin(), names.end(), cfg.controller.name) == names.end())
    return "name: unknown controller '" + cfg.controller.name + "' (known: " + join_names(names) +
           ")";
  control::ControllerSettings s;
  if (auto err = controller_settings_from(cfg, s)) return err;
  // A rig without a stator encoder (bus.signals encoder "none") has no theta, theta-dot.
  const auto traits = control::controller_traits(cfg.controller.name);
  if (traits && traits->needs_stator && !cfg.bus.signals.has(hal::Signal::stator_angle)) {
    std::vector<std::string> drive_only;
    for (const auto& n : names) {
      const auto t = control::controller_traits(n);
      if (t && !t->needs_stator) drive_only.push_back(n);
    }
    return "name: " + cfg.controller.name +
           " uses the bit end's angle and rate (theta, theta-dot), and bus.signals maps no "
           "stator encoder (encoder \"none\"); on the drive's own feedback alone run: " +
           join_names(drive_only);
  }
  if (!s.loop_check) {
    return "settings.loop_check: the daemon never runs a design its loop check has not passed "
           "(loop_check=false is for offline research only)";
  }
  // Ranges, (38), and the sampled closed loop at this period and delay (control::check_loop).
  if (auto err = control::validate(cfg.controller.name, s)) return "settings: " + *err;
  return std::nullopt;
}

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
    std::cerr << "bus load: "
              << (st.cfg.bus.interface == kSimInterface
                      ? std::string("none (the embedded simulator bus has no bit rate)")
                      : describe_bus_load(st.cfg))
              << "\n";
    return 0;
  }
  return std::nullopt;
}

}  // namespace rigdrive::daemon
