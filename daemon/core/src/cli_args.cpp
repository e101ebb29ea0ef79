#include "rigdrive/daemon/cli_args.hpp"

#include <charconv>
#include <string_view>

namespace rigdrive::daemon {

std::string usage_text() {
  return "usage: rigdrived [--config FILE] [--bus IFACE|sim] [--socket PATH] [--state-dir DIR]\n"
         "                 [--period-us N] [--armed] [--foreground] [--metrics-json FILE]\n"
         "       rigdrived --check-config FILE [overrides...]   validate, print effective config\n"
         "       rigdrived --help | --version\n"
         "Default config file: " +
         std::string(kDefaultConfigPath) + "\n";
}

std::variant<CliArgs, CliError> parse_cli(std::span<const char* const> argv) {
  CliArgs a;
  for (std::size_t i = 1; i < argv.size(); ++i) {
    const std::string_view arg = argv[i] == nullptr ? std::string_view{} : argv[i];
    auto value = [&](std::string_view opt) -> std::optional<std::string> {
      if (i + 1 >= argv.size() || argv[i + 1] == nullptr) return std::nullopt;
      (void)opt;
      return std::string(argv[++i]);
    };
    auto missing = [&](std::string_view opt) {
      return CliError{std::string(opt) + " needs a value"};
    };
    if (arg == "--help" || arg == "-h") {
      a.help = true;
    } else if (arg == "--version") {
      a.version = true;
    } else if (arg == "--foreground") {
      a.foreground = true;
    } else if (arg == "--armed") {
      a.armed = true;
    } else if (arg == "--config" || arg == "--check-config") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      a.config_path = *v;
      a.config_given = true;
      if (arg == "--check-config") a.check_only = true;
    } else if (arg == "--bus") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      a.bus = *v;
    } else if (arg == "--socket") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      a.socket = *v;
    } else if (arg == "--state-dir") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      a.state_dir = *v;
    } else if (arg == "--metrics-json") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      a.metrics_json = *v;
    } else if (arg == "--period-us") {
      auto v = value(arg);
      if (!v || v->empty()) return missing(arg);
      int64_t n = 0;
      const auto [p, ec] = std::from_chars(v->data(), v->data() + v->size(), n);
      if (ec != std::errc{} || p != v->data() + v->size() || n < 100 || n > 1'000'000)
        return CliError{"--period-us: '" + *v + "' is not an integer in 100..1000000"};
      a.period_us = n;
    } else {
      return CliError{"unknown argument '" + std::string(arg) + "'"};
    }
  }
  return a;
}

void apply_overrides(const CliArgs& a, Config& cfg) {
  if (a.bus) cfg.bus.interface = *a.bus;
  if (a.socket) cfg.status.socket_path = *a.socket;
  if (a.state_dir) cfg.persistence.state_dir = *a.state_dir;
  if (a.period_us) cfg.loop.period_ns = *a.period_us * 1000;
  if (a.armed) cfg.loop.start_armed = true;
}

}  // namespace rigdrive::daemon
