#include "rigdrive/plant/runner.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <ostream>
#include <string>

namespace rigdrive::plant {

std::optional<std::string> parse_timed_param(std::string_view text, const Params& p,
                                             TimedParam& out) {
  const auto colon = text.find(':');
  if (colon == std::string_view::npos || colon == 0) {
    return "expected T:NAME=VALUE, got '" + std::string(text) + "'";
  }
  const auto t_text = text.substr(0, colon);
  double t = 0.0;
  const auto* end = t_text.data() + t_text.size();
  auto [ptr, ec] = std::from_chars(t_text.data(), end, t);
  if (ec != std::errc() || ptr != end || !std::isfinite(t) || t < 0.0) {
    return "time of '" + std::string(text) + "' is not a number >= 0";
  }
  const auto assignment = text.substr(colon + 1);
  const auto eq = assignment.find('=');
  Params trial = p;
  if (auto err = set_param_assignment(trial, assignment)) return err;
  const auto name = assignment.substr(0, eq);
  if (name == "lateral_polar") return std::string("lateral_polar cannot change during a run");
  out.t_s = t;
  out.name = std::string(name);
  out.value = *get_param(trial, name == "damping" ? "damping_r" : name);
  return std::nullopt;
}

TorqueSource constant_torque(double torque_nm) {
  return [torque_nm](double, const State&) { return torque_nm; };
}

RunResult run_offline(Plant& plant, const RunOptions& options, const TorqueSource& torque,
                      const SampleSink& sink, const std::vector<TimedParam>& param_changes) {
  RunResult r;
  const auto wall0 = std::chrono::steady_clock::now();
  const auto wall = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  };
  if (!(options.dt_control_s > 0.0) || !(options.duration_s >= 0.0)) {
    r.status = Status::error("run: duration must be >= 0 and the control period > 0");
    return r;
  }
  // Integer period count: no drift of t from repeated addition.
  const auto periods = static_cast<long>(std::llround(options.duration_s / options.dt_control_s));
  const double t0 = plant.time_s();
  std::vector<TimedParam> changes = param_changes;
  std::stable_sort(changes.begin(), changes.end(),
                   [](const TimedParam& a, const TimedParam& b) { return a.t_s < b.t_s; });
  std::size_t next_change = 0;
  r.metrics = RunMetrics(options.ref_rho_m);
  r.metrics.sample(plant);
  for (long k = 0; k < periods; ++k) {
    // (half a period of slack: T on a period boundary applies at that boundary)
    while (next_change < changes.size() &&
           changes[next_change].t_s <= plant.time_s() + 0.5 * options.dt_control_s) {
      if (auto err = plant.set_param_now(changes[next_change].name, changes[next_change].value)) {
        r.status = Status::error("run: --set-at: " + *err);
        r.metrics.set_wall_seconds(wall());
        return r;
      }
      ++next_change;
    }
    Sample s;
    s.t_s = plant.time_s();
    s.x = plant.state();
    s.u_nm = torque(s.t_s, s.x);
    s.contact = plant.contact();
    s.bit_torque_nm = plant.bit_torque_nm();
    if (sink) sink(s);
    if (!std::isfinite(s.u_nm)) {
      r.status = Status::error(
          "run: torque source returned a non-finite torque at t=" + std::to_string(s.t_s) + " s");
      break;
    }
    const double t_next = t0 + static_cast<double>(k + 1) * options.dt_control_s;
    r.status = plant.advance(t_next - plant.time_s(), s.u_nm);
    if (!r.status.ok) break;
    r.metrics.sample(plant);
    ++r.periods;
  }
  r.metrics.set_wall_seconds(wall());
  return r;
}

std::string_view csv_header() {
  return "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,contact,F_normal,F_t,T_bit";
}

void write_csv_row(std::ostream& out, const Sample& s) {
  // Shortest round-trip text per value (std::to_chars): exact and several times faster than
  // iostream formatting, which dominated long runs with --csv.
  std::array<char, 14 * 26> buf{};
  char* p = buf.data();
  char* const end = buf.data() + buf.size();
  const auto put = [&](double v, bool comma) {
    if (comma) *p++ = ',';
    p = std::to_chars(p, end, v).ptr;
  };
  put(s.t_s, false);
  for (int i = 0; i < 8; ++i) put(s.x[i], true);
  put(s.u_nm, true);
  *p++ = ',';
  *p++ = s.contact.in_contact ? '1' : '0';
  put(s.contact.f_normal_n, true);
  put(s.contact.f_tangential_n, true);
  put(s.bit_torque_nm, true);
  *p++ = '\n';
  out.write(buf.data(), p - buf.data());
}

}  // namespace rigdrive::plant
