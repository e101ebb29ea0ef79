#include "scenario.hpp"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "offline_control.hpp"
#include "rigdrive/common/strict_json.hpp"

namespace rigdrive::plant::app {

namespace {

using json = nlohmann::json;
using Error = std::optional<std::string>;

Error number(const json& v, const std::string& key, double& out) {
  if (!v.is_number()) return key + ": must be a number";
  out = v.get<double>();
  if (!std::isfinite(out)) return key + ": must be finite";
  return std::nullopt;
}

Error positive(const json& v, const std::string& key, std::optional<double>& out) {
  double x = 0.0;
  if (auto e = number(v, key, x)) return e;
  if (!(x > 0)) return key + ": must be > 0";
  out = x;
  return std::nullopt;
}

Error read_x0(const json& v, Scenario& s) {
  if (!v.is_array() || v.size() != 8) return std::string("x0: expected 8 numbers");
  State x0;
  for (std::size_t i = 0; i < 8; ++i) {
    double x = 0.0;
    if (auto e = number(v[i], "x0[" + std::to_string(i) + "]", x)) return e;
    x0[static_cast<int>(i)] = x;
  }
  if (!(x0[kRho] >= 0)) return std::string("x0[0] (rho): must be >= 0");
  s.x0 = x0;
  return std::nullopt;
}

Error read_params(const json& v, Params& params) {
  if (!v.is_object()) return std::string("params: must be an object");
  for (const auto& [name, pv] : v.items()) {
    double x = 0.0;
    if (auto e = number(pv, "params." + name, x)) return e;
    if (auto e = set_param(params, name, x)) return "params: " + *e;
  }
  return std::nullopt;
}

Error read_set_at(const json& v, const Params& params, Scenario& s) {
  if (!v.is_array()) return std::string("set_at: expected an array of \"T:NAME=VALUE\"");
  for (const auto& item : v) {
    if (!item.is_string()) return std::string("set_at: expected strings");
    TimedParam tp;
    if (auto e = parse_timed_param(item.get<std::string>(), params, tp)) return "set_at: " + *e;
    s.set_at.push_back(tp);
  }
  return std::nullopt;
}

Error read_controllers(const json& v, Scenario& s) {
  if (!v.is_object()) return std::string("controllers: must be an object");
  for (const auto& [name, settings] : v.items()) {
    if (!settings.is_object()) return "controllers." + name + ": must be an object";
    OfflineControl probe;
    if (auto e = probe.select(name)) return "controllers." + name + ": " + *e;
    std::vector<std::string> sets;
    for (const auto& [sname, sv] : settings.items()) {
      double x = 0.0;
      if (auto e = number(sv, "controllers." + name + "." + sname, x)) return e;
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.17g", x);
      sets.push_back(sname + "=" + buf);
      if (auto e = probe.set(sets.back())) return "controllers." + name + ": " + *e;
    }
    s.controllers.emplace_back(name, std::move(sets));
  }
  return std::nullopt;
}

}  // namespace

Error parse_scenario(const std::string& text, const std::string& base_dir, bool keep_rig,
                     Params& params, Scenario& out) {
  json j;
  if (auto err = common::parse_json_strict(text, j)) return err->text();
  if (!j.is_object()) return std::string("top level must be an object");
  Scenario s;
  // The rig first: the parameters go on top of it.
  if (const auto it = j.find("rig"); it != j.end()) {
    if (!it->is_string()) return std::string("rig: must be a rig file's path (a string)");
    const std::string rel = it->get<std::string>();
    const std::string path = rel.starts_with('/') || base_dir.empty() ? rel : base_dir + "/" + rel;
    rig::Rig r;
    if (auto e = rig::load_rig_file(path, r)) return "rig: " + *e;
    if (!keep_rig) params = rig::plant_params(r);
    s.rig = r;
  }
  // The parameters first: set_at is checked against them.
  if (const auto it = j.find("params"); it != j.end()) {
    if (auto e = read_params(*it, params)) return e;
  }
  for (const auto& [key, v] : j.items()) {
    Error e;
    if (key == "description") {
      if (!v.is_string()) e = std::string("description: must be a string");
    } else if (key == "duration_s") {
      e = positive(v, key, s.duration_s);
    } else if (key == "dt_control_s") {
      e = positive(v, key, s.dt_control_s);
    } else if (key == "torque_nm") {
      double x = 0.0;
      e = number(v, key, x);
      s.torque_nm = x;
    } else if (key == "x0") {
      e = read_x0(v, s);
    } else if (key == "params" || key == "rig") {
      continue;
    } else if (key == "set_at") {
      e = read_set_at(v, params, s);
    } else if (key == "controllers") {
      e = read_controllers(v, s);
    } else {
      e = "unknown key '" + key +
          "' (valid: description, rig, duration_s, dt_control_s, torque_nm, x0, params, "
          "set_at, controllers)";
    }
    if (e) return e;
  }
  out = std::move(s);
  return std::nullopt;
}

Error read_scenario(const std::string& path, bool keep_rig, Params& params, Scenario& out) {
  std::string text;
  if (auto e = common::read_text_file(path, 1 << 20, text)) return "--scenario: " + *e;
  const auto slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash);
  if (auto e = parse_scenario(text, dir, keep_rig, params, out))
    return "--scenario " + path + ": " + *e;
  return std::nullopt;
}

std::optional<std::string> option_value_of(Args args, std::string_view name) {
  std::string value;
  const std::string with_eq = std::string(name) + "=";
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string_view a = args[i];
    if (a == name) {
      if (i + 1 >= args.size()) return std::nullopt;
      value = args[i + 1];
    } else if (a.starts_with(with_eq)) {
      value = a.substr(with_eq.size());
    }
  }
  return value;
}

std::optional<std::string> scenario_path_of(Args args) {
  return option_value_of(args, "--scenario");
}

}  // namespace rigdrive::plant::app
