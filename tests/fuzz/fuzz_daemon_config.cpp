// rigdrived's config loader (daemon/core/src/config.cpp, parse_config_text: what
// load_config_file runs on the file's text). Any text is accepted or refused with exactly one
// ConfigError with a message (never another exception); an accepted config passes check_config
// and survives to_json -> parse_config unchanged (the loader's documented round trip). The
// controller settings go through control::apply_setting (the daemon's validator without the
// Riccati design check, which is slow and numeric, not a parser).
#include <cstring>
#include <string>

#include "fuzz_check.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/config.hpp"

using namespace rigdrive;

namespace {
std::optional<std::string> settings_only(const daemon::Config& cfg) {
  control::ControllerSettings s;
  for (const auto& [name, value] : cfg.controller.settings) {
    if (auto err = control::apply_setting(s, name, value)) return "settings." + name + ": " + *err;
  }
  return std::nullopt;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  daemon::Config cfg;
  try {
    cfg = daemon::parse_config_text(text, "fuzz.json", settings_only);
  } catch (const daemon::ConfigError& e) {
    // what() is a C string: the problem must be visible after the (escaped) key.
    FUZZ_CHECK(std::strlen(e.what()) > daemon::printable(e.key()).size() + 2,
               "error without a message: '%s'", e.what());
    return 0;
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, "not a ConfigError: %s", e.what());
  }
  daemon::check_config(cfg, settings_only);  // must not throw for an accepted config
  const nlohmann::json j = daemon::to_json(cfg);
  daemon::Config back;
  try {
    back = daemon::parse_config(j, settings_only);
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, "to_json of an accepted config is refused: %s", e.what());
  }
  FUZZ_CHECK(daemon::to_json(back) == j, "to_json/parse_config round trip differs:\n%s\n%s",
             j.dump().c_str(), daemon::to_json(back).dump().c_str());
  return 0;
}
