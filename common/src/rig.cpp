#include "rigdrive/common/rig.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>

#include "rigdrive/common/json_section.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "rigdrive/common/strict_json.hpp"

namespace rigdrive::rig {
namespace {

constexpr std::array<std::string_view, 7> kRigKeys{
    "torque_limit_nm", "slew_limit_nm_per_s", "ref_speed_rad_s", "gear_ratio", "gear_efficiency",
    "lateral",         "description"};

// Model keys that describe the rotor's lateral motion (meaningless on a rig with lateral: false).
constexpr std::array<std::string_view, 14> kLateralKeys{
    "m", "m_b",  "e",  "K_r",       "K_t",       "K_p",           "D",
    "d", "rho0", "mu", "damping_r", "damping_t", "lateral_polar", "bending_chord"};

std::string num(double v) {
  std::ostringstream s;
  s.precision(12);
  s << v;
  return s.str();
}

std::string valid_keys() {
  std::string s;
  for (auto n : param_names()) s += std::string(s.empty() ? "" : ", ") + std::string(n);
  for (auto n : kRigKeys) s += ", " + std::string(n);
  return s;
}

std::string key_error(std::string_view where, std::string_view key, const std::string& what) {
  return std::string(where) + ": " + std::string(key) + ": " + what;
}

}  // namespace

std::span<const std::string_view> rig_keys() {
  return kRigKeys;
}

std::optional<std::string> validate(const Rig& r) {
  if (auto e = validate(r.model)) return e;
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(r.model.K_tor_nm_per_rad))
    return "K_tor must be > 0 (the designs need a torsion spring), got " +
           num(r.model.K_tor_nm_per_rad);
  if (!positive(r.torque_limit_nm))
    return "torque_limit_nm must be > 0, got " + num(r.torque_limit_nm);
  if (!(std::isfinite(r.slew_limit_nm_per_s) && r.slew_limit_nm_per_s >= 0.0))
    return "slew_limit_nm_per_s must be >= 0 (0 = unlimited), got " + num(r.slew_limit_nm_per_s);
  if (!positive(r.ref_speed_rad_s))
    return "ref_speed_rad_s must be > 0, got " + num(r.ref_speed_rad_s);
  if (!positive(r.gear_ratio))
    return "gear_ratio must be > 0 (motor turns per string turn), got " + num(r.gear_ratio);
  if (!(positive(r.gear_efficiency) && r.gear_efficiency <= 1.0))
    return "gear_efficiency must be in (0, 1], got " + num(r.gear_efficiency);
  if (!r.lateral && r.model.polar())
    return "lateral_polar: a rig with lateral: false has no rotor-centre coordinates";
  return std::nullopt;
}

std::optional<std::string> apply_rig_json(const nlohmann::json& obj, std::string_view where,
                                          Rig& out) {
  if (!obj.is_object()) {
    return std::string(where) + ": a rig must be a JSON object, got " + obj.type_name();
  }
  Rig r = out;
  // lateral first: it decides which model keys are allowed.
  if (const auto it = obj.find("lateral"); it != obj.end()) {
    if (!it->is_boolean())
      return key_error(where, "lateral",
                       std::string("must be true or false, got ") + common::json_type_name(*it));
    r.lateral = it->get<bool>();
  }
  for (const auto& [key, v] : obj.items()) {
    if (key == "lateral") continue;
    if (key == "description") {
      if (!v.is_string())
        return key_error(where, key, std::string("must be a string, got ") + v.type_name());
      continue;
    }
    const bool rig_key = std::find(kRigKeys.begin(), kRigKeys.end(), key) != kRigKeys.end();
    const bool model_key =
        std::find(param_names().begin(), param_names().end(), key) != param_names().end();
    if (!rig_key && !model_key)
      return key_error(where, key, "unknown key (valid: " + valid_keys() + ")");
    if (!v.is_number())
      return key_error(where, key,
                       std::string("must be a number, got ") + common::json_type_name(v));
    const double x = v.get<double>();
    if (!std::isfinite(x)) return key_error(where, key, "must be finite, got " + v.dump());
    if (!r.lateral &&
        std::find(kLateralKeys.begin(), kLateralKeys.end(), key) != kLateralKeys.end()) {
      return key_error(where, key,
                       "a rig with lateral: false has no lateral motion to describe; remove "
                       "the key");
    }
    if (model_key) {
      if (auto e = set_param(r.model, key, x)) return key_error(where, key, *e + ", got " + num(x));
    } else if (key == "torque_limit_nm") {
      r.torque_limit_nm = x;
    } else if (key == "slew_limit_nm_per_s") {
      r.slew_limit_nm_per_s = x;
    } else if (key == "ref_speed_rad_s") {
      r.ref_speed_rad_s = x;
    } else if (key == "gear_ratio") {
      r.gear_ratio = x;
    } else if (key == "gear_efficiency") {
      r.gear_efficiency = x;
    }
  }
  if (auto e = validate(r)) return std::string(where) + ": " + *e;
  out = std::move(r);
  return std::nullopt;
}

std::optional<std::string> parse_rig_text(std::string_view text, std::string_view where, Rig& out) {
  nlohmann::json doc;
  if (auto e = common::parse_json_strict(text, doc)) return std::string(where) + ": " + e->text();
  return apply_rig_json(doc, where, out);
}

std::optional<std::string> load_rig_file(const std::string& path, Rig& out) {
  std::string text;
  if (auto e = common::read_text_file(path, 1 << 20, text)) return "rig file: " + *e;
  return parse_rig_text(text, path, out);
}

nlohmann::json to_json(const Rig& r) {
  nlohmann::json j = nlohmann::json::object();
  j["lateral"] = r.lateral;
  for (auto n : param_names()) {
    if (n == "damping") continue;
    if (!r.lateral && std::find(kLateralKeys.begin(), kLateralKeys.end(), n) != kLateralKeys.end())
      continue;
    j[std::string(n)] = *get_param(r.model, n);
  }
  j["torque_limit_nm"] = r.torque_limit_nm;
  j["slew_limit_nm_per_s"] = r.slew_limit_nm_per_s;
  j["ref_speed_rad_s"] = r.ref_speed_rad_s;
  if (r.gear_ratio != 1.0 || r.gear_efficiency != 1.0) {
    j["gear_ratio"] = r.gear_ratio;
    j["gear_efficiency"] = r.gear_efficiency;
  }
  return j;
}

Params plant_params(const Rig& r) {
  Params p = r.model;
  if (!r.lateral) {
    p.m_b_kg = 0.0;
    p.e_m = 0.0;
    p.K_r_n_per_m = 0.0;
    p.K_t_n_per_m = 0.0;
    p.rho0_m = 0.0;
    p.damping_r_ns_per_m = 0.0;
    p.damping_t_ns_per_m = 0.0;
    p.lateral_polar = 0.0;
  }
  return p;
}

double rotor_inertia_kgm2(const Rig& r) {
  const Params& p = r.model;
  if (!r.lateral) return p.I2_kgm2;
  const double mt = p.m_kg + p.m_b_kg;
  return p.I2_kgm2 + p.e_m * p.e_m * p.m_kg * p.m_b_kg / mt;
}

double drive_inertia_kgm2(const Rig& r) {
  return r.model.I1_kgm2 + rotor_inertia_kgm2(r);
}

double torsion_mode_rad_s(const Rig& r) {
  return std::sqrt(r.model.K_tor_nm_per_rad *
                   (1.0 / r.model.I1_kgm2 + 1.0 / rotor_inertia_kgm2(r)));
}

double bit_mode_rad_s(const Rig& r) {
  return std::sqrt(r.model.K_tor_nm_per_rad / r.model.I1_kgm2);
}

double clearance_m(const Rig& r) {
  return r.model.clearance_m();
}

double reference_rho_m(const Rig& r) {
  // The paper's 0.019 m of its clearance, scaled (exactly 0.019 on the paper's rig).
  return r.lateral ? 0.019 * (clearance_m(r) / Params{}.clearance_m()) : 0.0;
}

}  // namespace rigdrive::rig
