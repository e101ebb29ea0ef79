// rigdrived command line. Parsing is pure: it returns what was asked or an error text; main()
// prints the error and exits 2.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <variant>

#include "rigdrive/daemon/config.hpp"

namespace rigdrive::daemon {

inline constexpr const char* kDefaultConfigPath = "/etc/rigdrive/rigdrive.json";

struct CliArgs {
  std::string config_path = kDefaultConfigPath;
  bool config_given = false;  // --config or --check-config named a file
  bool check_only = false;    // --check-config FILE: validate, print effective config, exit
  bool help = false;
  bool version = false;
  bool foreground = false;  // log to stderr (else to the journal when under systemd)
  std::optional<std::string> bus;
  std::optional<std::string> socket;
  std::optional<std::string> state_dir;
  std::optional<int64_t> period_us;
  bool armed = false;
  std::optional<std::string> metrics_json;  // --metrics-json FILE: run metrics written at exit
  std::optional<std::string> record;        // --record FILE: CSV of every cycle (record.hpp)
  // --latency-test N: stop after N cycles and print the loop's timing histograms (all bins) as
  // one JSON line on stdout (scripts/latency_bench.py, docs/performance.md).
  std::optional<int64_t> latency_test_cycles;
};

struct CliError {
  std::string message;
};

std::variant<CliArgs, CliError> parse_cli(std::span<const char* const> argv);
// Applies the per-machine overrides to a parsed config (then re-run check_config).
void apply_overrides(const CliArgs& args, Config& cfg);
std::string usage_text();

}  // namespace rigdrive::daemon
