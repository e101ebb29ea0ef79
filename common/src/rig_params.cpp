#include "rigdrive/common/rig_params.hpp"

#include <array>
#include <charconv>
#include <cmath>
#include <string>

namespace rigdrive::rig {
namespace {

struct Field {
  std::string_view name;
  double Params::*member;
  bool must_be_positive;  // else: must be >= 0
  bool is_flag = false;   // 0 or 1 only
};

constexpr std::array<Field, 24> kFields{{
    {"m", &Params::m_kg, true},
    {"m_b", &Params::m_b_kg, false},
    {"I1", &Params::I1_kgm2, true},
    {"I2", &Params::I2_kgm2, true},
    {"K_r", &Params::K_r_n_per_m, false},
    {"K_t", &Params::K_t_n_per_m, false},
    {"K_tor", &Params::K_tor_nm_per_rad, false},
    {"K_p", &Params::K_p_n_per_m, false},
    {"D", &Params::D_m, true},
    {"d", &Params::d_m, true},
    {"rho0", &Params::rho0_m, false},
    {"e", &Params::e_m, false},
    {"mu", &Params::mu, false},
    {"damping_r", &Params::damping_r_ns_per_m, false},
    {"damping_t", &Params::damping_t_ns_per_m, false},
    {"damping_tor", &Params::damping_tor_nms_per_rad, false},
    {"lateral_polar", &Params::lateral_polar, false, true},
    {"bending_chord", &Params::bending_chord, false, true},
    {"bit_wob_n", &Params::bit_wob_n, false},
    {"bit_radius_m", &Params::bit_radius_m, true},
    {"bit_mu_static", &Params::bit_mu_static, false},
    {"bit_mu_coulomb", &Params::bit_mu_coulomb, false},
    {"bit_gamma_s_per_rad", &Params::bit_gamma_s_per_rad, false},
    {"bit_stick_band_rad_s", &Params::bit_stick_band_rad_s, true},
}};

constexpr std::array<std::string_view, 25> kNames{"m",
                                                  "m_b",
                                                  "I1",
                                                  "I2",
                                                  "K_r",
                                                  "K_t",
                                                  "K_tor",
                                                  "K_p",
                                                  "D",
                                                  "d",
                                                  "rho0",
                                                  "e",
                                                  "mu",
                                                  "damping_r",
                                                  "damping_t",
                                                  "damping_tor",
                                                  "damping",
                                                  "lateral_polar",
                                                  "bending_chord",
                                                  "bit_wob_n",
                                                  "bit_radius_m",
                                                  "bit_mu_static",
                                                  "bit_mu_coulomb",
                                                  "bit_gamma_s_per_rad",
                                                  "bit_stick_band_rad_s"};

std::string valid_names() {
  std::string s;
  for (auto n : kNames) {
    if (!s.empty()) s += ", ";
    s += n;
  }
  return s;
}

std::optional<std::string> check_value(const Field& f, double v) {
  if (!std::isfinite(v)) return "parameter " + std::string(f.name) + " must be finite";
  if (f.must_be_positive && !(v > 0)) return "parameter " + std::string(f.name) + " must be > 0";
  if (!f.must_be_positive && v < 0) return "parameter " + std::string(f.name) + " must be >= 0";
  if (f.is_flag && v != 0.0 && v != 1.0) {
    return "parameter " + std::string(f.name) + " is a flag: 0 or 1";
  }
  return std::nullopt;
}

}  // namespace

std::span<const std::string_view> param_names() {
  return kNames;
}

std::optional<std::string> set_param(Params& p, std::string_view name, double value) {
  if (name == "damping") {
    for (auto n : {"damping_r", "damping_t", "damping_tor"}) {
      if (auto err = set_param(p, n, value)) return err;
    }
    return std::nullopt;
  }
  for (const auto& f : kFields) {
    if (f.name != name) continue;
    if (auto err = check_value(f, value)) return err;
    Params trial = p;
    trial.*(f.member) = value;
    if (auto err = validate(trial)) return err;
    p = trial;
    return std::nullopt;
  }
  return "unknown parameter '" + std::string(name) + "' (valid: " + valid_names() + ")";
}

std::optional<std::string> set_param_assignment(Params& p, std::string_view text) {
  const auto eq = text.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return "expected NAME=VALUE, got '" + std::string(text) + "'";
  }
  const auto name = text.substr(0, eq);
  const auto value_text = text.substr(eq + 1);
  double value = 0.0;
  const auto* end = value_text.data() + value_text.size();
  auto [ptr, ec] = std::from_chars(value_text.data(), end, value);
  if (value_text.empty() || ec != std::errc() || ptr != end) {
    return "value of parameter " + std::string(name) + " is not a number: '" +
           std::string(value_text) + "'";
  }
  return set_param(p, name, value);
}

std::optional<double> get_param(const Params& p, std::string_view name) {
  for (const auto& f : kFields) {
    if (f.name == name) return p.*(f.member);
  }
  return std::nullopt;
}

std::optional<std::string> validate(const Params& p) {
  for (const auto& f : kFields) {
    if (auto err = check_value(f, p.*(f.member))) return err;
  }
  if (!(p.D_m > p.d_m)) return std::string("shell diameter D must exceed rotor diameter d");
  if (p.bit_mu_coulomb > p.bit_mu_static) {
    return std::string("bit_mu_coulomb must not exceed bit_mu_static (velocity weakening)");
  }
  return std::nullopt;
}

}  // namespace rigdrive::rig
