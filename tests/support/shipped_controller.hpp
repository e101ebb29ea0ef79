// The controller the shipped configuration (config/rigdrive.json) selects, as rigdrive-sim
// offline options: control quality is judged on it with its defaults, not on a tuned copy.
#pragma once

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace rigdrive::test {

struct ShippedController {
  std::string name;
  std::vector<std::string> args;  // --controller NAME --controller-set K=V ...
};

// config_path: the shipped config file. Settings are passed as the daemon passes them (numbers
// and booleans as JSON prints them, strings as they are).
inline ShippedController shipped_controller(const std::string& config_path) {
  std::ifstream in(config_path);
  const nlohmann::json cfg = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/true,
                                                   /*ignore_comments=*/true);
  ShippedController c;
  c.name = cfg.at("controller").at("name").get<std::string>();
  c.args = {"--controller", c.name};
  if (cfg["controller"].contains("settings")) {
    for (const auto& [k, v] : cfg["controller"]["settings"].items()) {
      c.args.emplace_back("--controller-set");
      c.args.push_back(k + "=" + (v.is_string() ? v.get<std::string>() : v.dump()));
    }
  }
  return c;
}

}  // namespace rigdrive::test
