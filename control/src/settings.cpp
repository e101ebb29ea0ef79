#include <charconv>
#include <cmath>
#include <functional>
#include <string>
#include <utility>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/sampled.hpp"
#include "rigdrive/control/torsion.hpp"
#include "rigdrive/control/whirl.hpp"

namespace rigdrive::control {
namespace {

std::optional<double> parse_double(std::string_view v) {
  while (!v.empty() && v.front() == ' ') v.remove_prefix(1);
  while (!v.empty() && v.back() == ' ') v.remove_suffix(1);
  if (v.empty()) return std::nullopt;
  double out = 0.0;
  const auto* end = v.data() + v.size();
  auto [p, ec] = std::from_chars(v.data(), end, out);
  if (ec != std::errc() || p != end || !std::isfinite(out)) return std::nullopt;
  return out;
}

std::optional<bool> parse_bool(std::string_view v) {
  if (v == "1" || v == "true" || v == "yes" || v == "on") return true;
  if (v == "0" || v == "false" || v == "no" || v == "off") return false;
  return std::nullopt;
}

// Comma-separated list of numbers.
std::optional<std::vector<double>> parse_list(std::string_view v) {
  std::vector<double> out;
  while (true) {
    const auto c = v.find(',');
    auto d = parse_double(v.substr(0, c));
    if (!d) return std::nullopt;
    out.push_back(*d);
    if (c == std::string_view::npos) break;
    v.remove_prefix(c + 1);
  }
  return out;
}

using Setter = std::function<std::optional<std::string>(ControllerSettings&, std::string_view)>;

Setter number(double ControllerSettings::*m) {
  return [m](ControllerSettings& s, std::string_view v) -> std::optional<std::string> {
    auto d = parse_double(v);
    if (!d) return "expected a finite number, got '" + std::string(v) + "'";
    s.*m = *d;
    return std::nullopt;
  };
}

// "a,b,c,d" sets all four; a single number sets all four to it.
Setter array4(std::array<double, 4> ControllerSettings::*m) {
  return [m](ControllerSettings& s, std::string_view v) -> std::optional<std::string> {
    auto l = parse_list(v);
    if (!l || (l->size() != 4 && l->size() != 1)) {
      return "expected 4 comma-separated numbers (or one for all four), got '" + std::string(v) +
             "'";
    }
    for (std::size_t i = 0; i < 4; ++i) (s.*m)[i] = l->size() == 1 ? (*l)[0] : (*l)[i];
    return std::nullopt;
  };
}

struct Entry {
  const char* name;
  Setter set;
  std::optional<std::array<double, 4> ControllerSettings::*> arr;  // for NAME.i element access
};

const std::vector<Entry>& table() {
  using S = ControllerSettings;
  static const std::vector<Entry> t = [] {
    std::vector<Entry> e;
    e.push_back({"law",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   if (v == "proof")
                     s.law = LawVariant::proof;
                   else if (v == "literal")
                     s.law = LawVariant::literal;
                   else
                     return "expected 'proof' or 'literal', got '" + std::string(v) + "'";
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"theta_bound",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   if (v == "none")
                     s.theta_bound = ThetaBound::none;
                   else if (v == "projection")
                     s.theta_bound = ThetaBound::projection;
                   else if (v == "sigma")
                     s.theta_bound = ThetaBound::sigma;
                   else
                     return "expected none|projection|sigma, got '" + std::string(v) + "'";
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"design",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   if (v == "sampled")
                     s.design = Design::sampled;
                   else if (v == "paper")
                     s.design = Design::paper;
                   else
                     return "expected 'sampled' or 'paper', got '" + std::string(v) + "'";
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"kernel",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   if (v == "fast")
                     s.kernel = Kernel::fast;
                   else if (v == "reference")
                     s.kernel = Kernel::reference;
                   else
                     return "expected 'fast' or 'reference', got '" + std::string(v) + "'";
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"loop_check",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   auto b = parse_bool(v);
                   if (!b) return "expected true|false, got '" + std::string(v) + "'";
                   s.loop_check = *b;
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"solve_p",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   auto b = parse_bool(v);
                   if (!b) return "expected true|false, got '" + std::string(v) + "'";
                   s.solve_p = *b;
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"fuzzy_sets",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   auto d = parse_double(v);
                   if (!d || *d != std::floor(*d) || *d < 2 || *d > 64) {
                     return "expected an integer in [2, 64], got '" + std::string(v) + "'";
                   }
                   s.fuzzy_sets = static_cast<int>(*d);
                   return std::nullopt;
                 },
                 std::nullopt});
    e.push_back({"setpoints",
                 [](S& s, std::string_view v) -> std::optional<std::string> {
                   // "t1:w1,t2:w2" (seconds : rad/s); empty clears.
                   std::vector<SpeedSetpoint> out;
                   std::string_view rest = v;
                   while (!rest.empty()) {
                     const auto c = rest.find(',');
                     const std::string_view item = rest.substr(0, c);
                     const auto colon = item.find(':');
                     auto tt = colon == std::string_view::npos
                                   ? std::nullopt
                                   : parse_double(item.substr(0, colon));
                     auto ww = colon == std::string_view::npos
                                   ? std::nullopt
                                   : parse_double(item.substr(colon + 1));
                     if (!tt || !ww) {
                       return "expected t:speed[,t:speed...], got '" + std::string(item) + "'";
                     }
                     out.push_back({*tt, *ww});
                     if (c == std::string_view::npos) break;
                     rest.remove_prefix(c + 1);
                   }
                   s.setpoints = std::move(out);
                   return std::nullopt;
                 },
                 std::nullopt});
    for (int i = 0; i < 8; ++i) {
      static const char* const kNames[8][2] = {{"range.rho.min", "range.rho.max"},
                                               {"range.theta.min", "range.theta.max"},
                                               {"range.phi.min", "range.phi.max"},
                                               {"range.alpha.min", "range.alpha.max"},
                                               {"range.rho_dot.min", "range.rho_dot.max"},
                                               {"range.theta_dot.min", "range.theta_dot.max"},
                                               {"range.phi_dot.min", "range.phi_dot.max"},
                                               {"range.alpha_dot.min", "range.alpha_dot.max"}};
      for (int side = 0; side < 2; ++side) {
        e.push_back({kNames[i][side],
                     [i, side](S& s, std::string_view v) -> std::optional<std::string> {
                       auto d = parse_double(v);
                       if (!d) return "expected a finite number, got '" + std::string(v) + "'";
                       auto& r = s.ranges[static_cast<std::size_t>(i)];
                       (side == 0 ? r.min : r.max) = *d;
                       return std::nullopt;
                     },
                     std::nullopt});
      }
    }
    const std::pair<const char*, std::array<double, 4> S::*> arrays[] = {
        {"k1", &S::k1},
        {"k2", &S::k2},
        {"p1", &S::p1},
        {"p2", &S::p2},
        {"p4", &S::p4},
        {"theta_f_init", &S::theta_f_init},
        {"theta_g_init", &S::theta_g_init}};
    for (const auto& [n, m] : arrays) e.push_back({n, array4(m), m});
    const std::pair<const char*, double S::*> numbers[] = {
        {"rho_att", &S::rho_att},
        {"r_scale", &S::r_scale},
        {"q_weight", &S::q_weight},
        {"gamma_f", &S::gamma_f},
        {"gamma_g", &S::gamma_g},
        {"kappa_f", &S::kappa_f},
        {"kappa_g", &S::kappa_g},
        {"boundary_layer", &S::boundary_layer},
        {"g_reg", &S::g_reg},
        {"fuzzy_width", &S::fuzzy_width},
        {"theta_f_max", &S::theta_f_max},
        {"theta_g_max", &S::theta_g_max},
        {"sigma_mod", &S::sigma_mod},
        {"period_s", &S::period_s},
        {"delay_s", &S::delay_s},
        {"delay_periods", &S::delay_periods},
        {"lq_q_angle", &S::lq_q_angle},
        {"lq_q_speed", &S::lq_q_speed},
        {"lq_r_torque", &S::lq_r_torque},
        {"pid_kp", &S::pid_kp},
        {"pid_ki", &S::pid_ki},
        {"pid_kd", &S::pid_kd},
        {"pid_integral_limit_nm", &S::pid_integral_limit_nm},
        {"pid_inertia_ff", &S::pid_inertia_ff},
        {"open_loop_torque_nm", &S::open_loop_torque_nm},
        {"ref_rho_m", &S::ref_rho_m},
        {"ref_accel_rad_s2", &S::ref_accel_rad_s2},
        {"whirl_gain_ns", &S::whirl_gain_ns},
        {"whirl_torque_max_nm", &S::whirl_torque_max_nm},
        {"whirl_filter_s", &S::whirl_filter_s},
        {"whirl_decouple_s", &S::whirl_decouple_s},
        {"whirl_inertia_kgm2", &S::whirl_inertia_kgm2},
        {"softspeed_impedance_scale", &S::softspeed_impedance_scale},
        {"softspeed_freq_rad_s", &S::softspeed_freq_rad_s},
        {"torsion_gain_nms", &S::torsion_gain_nms},
        {"torsion_torque_max_nm", &S::torsion_torque_max_nm},
    };
    for (const auto& [n, m] : numbers) e.push_back({n, number(m), std::nullopt});
    return e;
  }();
  return t;
}

}  // namespace

std::vector<std::string> setting_names() {
  std::vector<std::string> out;
  for (const auto& e : table()) out.emplace_back(e.name);
  return out;
}

namespace {
// Settings that became the rig's (issue 21): the key in the rig file that replaces each.
struct MovedSetting {
  std::string_view setting, rig_key;
};
constexpr MovedSetting kMovedToRig[] = {
    {"nominal_I1_kgm2", "I1"},
    {"nominal_I2_kgm2", "I2"},
    {"nominal_K_tor_nm_per_rad", "K_tor"},
    {"nominal_m_kg", "m"},
    {"nominal_m_b_kg", "m_b"},
    {"nominal_e_m", "e"},
    {"torque_limit_nm", "torque_limit_nm"},
    {"slew_limit_nm_per_s", "slew_limit_nm_per_s"},
    {"ref_speed_rad_s", "ref_speed_rad_s"},
};
}  // namespace

std::optional<std::string> moved_to_rig(std::string_view name) {
  for (const auto& m : kMovedToRig) {
    if (m.setting == name) {
      return "'" + std::string(name) + "' is no longer a controller setting: the controller " +
             "designs from the rig, so set '" + std::string(m.rig_key) +
             "' in the rig file instead (docs/rigs.md)";
    }
  }
  return std::nullopt;
}

std::optional<std::string> apply_setting(ControllerSettings& s, std::string_view name,
                                         std::string_view value) {
  if (auto moved = moved_to_rig(name)) return moved;
  // NAME.i (i = 1..4) sets one element of a 4-vector, e.g. k1.4=70.
  std::string_view base = name;
  int index = -1;
  if (const auto dot = name.rfind('.'); dot != std::string_view::npos && dot + 2 == name.size() &&
                                        name[dot + 1] >= '1' && name[dot + 1] <= '4') {
    base = name.substr(0, dot);
    index = name[dot + 1] - '1';
  }
  for (const auto& e : table()) {
    if (index >= 0 && e.arr && base == e.name) {
      auto d = parse_double(value);
      if (!d)
        return std::string(name) + ": expected a finite number, got '" + std::string(value) + "'";
      (s.**e.arr)[static_cast<std::size_t>(index)] = *d;
      return std::nullopt;
    }
    if (name == e.name) {
      ControllerSettings copy = s;
      if (auto err = e.set(copy, value)) return std::string(name) + ": " + *err;
      s = std::move(copy);
      return std::nullopt;
    }
  }
  return "unknown controller setting '" + std::string(name) + "'";
}

std::optional<std::string> apply_setting(ControllerSettings& s, std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return "expected NAME=VALUE, got '" + std::string(assignment) + "'";
  }
  return apply_setting(s, assignment.substr(0, eq), assignment.substr(eq + 1));
}

std::optional<std::string> validate(const ControllerSettings& in) {
  if (auto e = rig::validate(in.rig)) return "rig: " + *e;
  const ControllerSettings s = with_rig_defaults(in);
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  auto nonneg = [](double v) { return std::isfinite(v) && v >= 0.0; };
  if (!(s.rho_att > 0.0 && s.rho_att < 1.0)) return "rho_att must be in (0, 1)";
  if (!positive(s.r_scale)) return "r_scale must be > 0";
  if (!positive(s.q_weight)) return "q_weight must be > 0 (Q positive definite)";
  if (!nonneg(s.gamma_f) || !nonneg(s.gamma_g)) return "gamma_f and gamma_g must be >= 0";
  if (!nonneg(s.kappa_f)) return "kappa_f must be >= 0";
  if (!(s.kappa_g >= 0.0 && s.kappa_g < 1.0)) return "kappa_g must be in [0, 1)";
  if (!nonneg(s.boundary_layer)) return "boundary_layer must be >= 0";
  if (!positive(s.g_reg)) return "g_reg must be > 0";
  if (s.fuzzy_sets < 2 || s.fuzzy_sets > 64) return "fuzzy_sets must be in [2, 64]";
  if (!positive(s.fuzzy_width)) return "fuzzy_width must be > 0";
  static const char* const kRange[8] = {"rho",     "theta",     "phi",     "alpha",
                                        "rho_dot", "theta_dot", "phi_dot", "alpha_dot"};
  for (std::size_t i = 0; i < 8; ++i) {
    if (!(std::isfinite(s.ranges[i].min) && std::isfinite(s.ranges[i].max) &&
          s.ranges[i].max > s.ranges[i].min)) {
      return std::string("range.") + kRange[i] + ": max must be > min";
    }
  }
  for (std::size_t i = 0; i < 4; ++i) {
    if (!std::isfinite(s.theta_f_init[i]) || !std::isfinite(s.theta_g_init[i])) {
      return "theta_f_init / theta_g_init must be finite";
    }
  }
  if (!positive(s.theta_f_max) || !positive(s.theta_g_max))
    return "theta_f_max and theta_g_max must be > 0";
  if (!nonneg(s.sigma_mod)) return "sigma_mod must be >= 0";
  if (!positive(s.period_s) || s.period_s > 1.0) return "period_s must be in (0, 1] s";
  if (!(std::isfinite(s.delay_s) && s.delay_s >= 0.0 && s.delay_s <= s.period_s)) {
    return "delay_s must be in [0, period_s] (sample to torque applied, at most one period)";
  }
  if (!(std::isfinite(s.delay_periods) && s.delay_periods >= 0.0 && s.delay_periods <= 1.0)) {
    return "delay_periods must be in [0, 1] (the delay as a fraction of the period)";
  }
  if (s.delay_s + s.delay_periods * s.period_s > s.period_s * (1.0 + 1e-12)) {
    return "delay_s + delay_periods * period_s must not exceed period_s (at most one period)";
  }
  if (!positive(s.lq_q_angle) || !positive(s.lq_q_speed) || !positive(s.lq_r_torque)) {
    return "lq_q_angle, lq_q_speed and lq_r_torque must be > 0";
  }
  if (!nonneg(s.pid_kp) || !nonneg(s.pid_ki) || !nonneg(s.pid_kd) || !nonneg(s.pid_inertia_ff)) {
    return "pid_kp, pid_ki, pid_kd and pid_inertia_ff must be >= 0";
  }
  if (!nonneg(s.pid_integral_limit_nm)) return "pid_integral_limit_nm must be >= 0";
  if (!std::isfinite(s.open_loop_torque_nm)) return "open_loop_torque_nm must be finite";
  if (!std::isfinite(s.ref_rho_m)) return "ref_rho_m must be finite";
  if (!nonneg(s.ref_accel_rad_s2)) return "ref_accel_rad_s2 must be >= 0 (0 = step)";
  for (const auto& sp : s.setpoints) {
    if (!(sp.t_s > 0.0) || !std::isfinite(sp.t_s) || !std::isfinite(sp.speed_rad_s)) {
      return "setpoints: times must be > 0 and speeds finite";
    }
  }
  if (auto w = validate_whirl(s)) return w;
  if (auto w = validate_torsion(s)) return w;
  const PResult p = design_p(s);
  if (p.error) return p.error;
  return std::nullopt;
}

std::optional<std::string> validate(std::string_view name, const ControllerSettings& in) {
  if (auto err = validate(in)) return err;
  const ControllerSettings s = with_rig_defaults(in);
  const auto traits = controller_traits(name);
  if (!traits) return "unknown controller '" + std::string(name) + "'";
  if (traits->needs_lateral && !s.rig.lateral) {
    return std::string(name) + " damps the rotor's lateral whirl (rho), and the rig has " +
           "lateral: false (no lateral motion, no displacement probes): choose a controller " +
           "without -whirl";
  }
  if (traits->needs_lateral && !(s.whirl_gain_ns > 0.0) && std::isnan(in.whirl_gain_ns)) {
    return std::string(name) + ": the rig has no unbalance (m_b e = 0), so the whirl damping " +
           "has no lever to derive its gain from; set whirl_gain_ns or choose a controller " +
           "without -whirl";
  }
  if (!s.loop_check) return std::nullopt;
  if (check_loop(name, s, false).ok) return std::nullopt;
  return check_loop(name, s, true).message;  // again, with the longest period for the message
}

}  // namespace rigdrive::control
