// The simulator's JSON config (plant_sim/app/run_config.cpp, apply_config_json: what
// `rigdrive-sim run --config FILE` runs on the file's text). Any text is applied or refused with
// a message naming the problem; nothing throws; an applied config leaves every value in its
// documented range.
#include <cmath>
#include <string>

#include "fuzz_check.hpp"
#include "run_config.hpp"

using namespace rigdrive::plant;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  app::RunConfig cfg;
  std::optional<std::string> err;
  try {
    err = app::apply_config_json(text, cfg);
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, "apply_config_json threw: %s", e.what());
  }
  if (err) {
    FUZZ_CHECK(!err->empty(), "refused without a message");
    return 0;
  }
  FUZZ_CHECK(cfg.period_ns >= 50'000 && cfg.period_ns <= 1'000'000'000, "period_ns %lld",
             static_cast<long long>(cfg.period_ns));
  FUZZ_CHECK(cfg.realtime_step_ns >= 100'000 && cfg.realtime_step_ns <= 100'000'000,
             "realtime_step_ns");
  FUZZ_CHECK(cfg.nodes.heartbeat_period_ns >= 0 && cfg.nodes.rpdo_timeout_ns >= 0, "times");
  for (int i = 0; i < 8; ++i) FUZZ_CHECK(std::isfinite(cfg.x0[i]), "x0[%d] not finite", i);
  FUZZ_CHECK(std::abs(cfg.initial_disturbance_nm) <= 1.0, "disturbance");
  for (const auto& f : cfg.faults) FUZZ_CHECK(f.at_s >= 0 && std::isfinite(f.at_s), "fault time");
  // What parse_run_args does next must not crash on it either.
  (void)validate(cfg.params);
  (void)nodes::validate(cfg.nodes);
  return 0;
}
