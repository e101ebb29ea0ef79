#include "rigdrive/daemon/cli_args.hpp"

#include <charconv>
#include <string_view>
#include <vector>

#include "rigdrive/common/cli_options.hpp"

namespace rigdrive::daemon {

std::string usage_text() {
  return "usage: rigdrived [--config FILE] [--bus IFACE|sim] [--socket PATH] [--state-dir DIR]\n"
         "                 [--period-us N] [--armed] [--foreground] [--metrics-json FILE]\n"
         "                 [--record FILE]   CSV of every cycle (docs/daemon.md)\n"
         "                 [--latency-test N]   stop after N cycles, timing JSON on stdout\n"
         "       rigdrived --check-config FILE [overrides...]   validate, print effective config\n"
         "       rigdrived --help | --version\n"
         "Default config file: " +
         std::string(kDefaultConfigPath) + "\n";
}

namespace {

using Option = common::CliOption<CliArgs>;

Option flag(std::string_view name, bool CliArgs::*field) {
  return {name, "", "", [field](CliArgs& a, std::string_view) -> common::CliError {
            a.*field = true;
            return std::nullopt;
          }};
}

Option text(std::string_view name, std::optional<std::string> CliArgs::*field) {
  return {name, "VALUE", "", [field](CliArgs& a, std::string_view v) -> common::CliError {
            a.*field = std::string(v);
            return std::nullopt;
          }};
}

// --config FILE, or --check-config FILE (validate, print, exit).
Option config_file(std::string_view name, bool check_only) {
  return {name, "FILE", "", [check_only](CliArgs& a, std::string_view v) -> common::CliError {
            a.config_path = v;
            a.config_given = true;
            if (check_only) a.check_only = true;
            return std::nullopt;
          }};
}

// --latency-test N: a whole number of cycles, 1..10^9.
common::CliError parse_latency_cycles(CliArgs& a, std::string_view v) {
  int64_t n = 0;
  const auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), n);
  if (ec != std::errc{} || p != v.data() + v.size() || n < 1 || n > 1'000'000'000)
    return "--latency-test: '" + std::string(v) + "' is not a number of cycles in 1..1000000000";
  a.latency_test_cycles = n;
  return std::nullopt;
}

const std::vector<Option>& options() {
  static const std::vector<Option> kOptions{
      flag("--help", &CliArgs::help),
      flag("-h", &CliArgs::help),
      flag("--version", &CliArgs::version),
      flag("--foreground", &CliArgs::foreground),
      flag("--armed", &CliArgs::armed),
      config_file("--config", false),
      config_file("--check-config", true),
      text("--bus", &CliArgs::bus),
      text("--socket", &CliArgs::socket),
      text("--state-dir", &CliArgs::state_dir),
      text("--metrics-json", &CliArgs::metrics_json),
      text("--record", &CliArgs::record),
      {"--period-us", "N", "",
       [](CliArgs& a, std::string_view v) -> common::CliError {
         int64_t n = 0;
         const auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), n);
         if (ec != std::errc{} || p != v.data() + v.size() || n < 100 || n > 1'000'000)
           return "--period-us: '" + std::string(v) + "' is not an integer in 100..1000000";
         a.period_us = n;
         return std::nullopt;
       }},
      {"--latency-test", "N", "", &parse_latency_cycles},
  };
  return kOptions;
}

// rigdrived's words: "--bus needs a value" (also for an empty one), no "--name=value".
constexpr common::CliStyle kStyle{false, false, true, "unknown argument"};

}  // namespace

std::variant<CliArgs, CliError> parse_cli(std::span<const char* const> argv) {
  std::vector<std::string_view> args;
  for (std::size_t i = 1; i < argv.size(); ++i)
    args.emplace_back(argv[i] == nullptr ? std::string_view{} : std::string_view(argv[i]));
  CliArgs a;
  if (auto e =
          common::parse_options(std::span<const std::string_view>(args), options(), a, kStyle)) {
    return CliError{*e};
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
