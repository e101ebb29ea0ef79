#include "rigdrive/plant/runner.hpp"

#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <ostream>
#include <string>

namespace rigdrive::plant {

TorqueSource constant_torque(double torque_nm) {
  return [torque_nm](double, const State&) { return torque_nm; };
}

RunResult run_offline(Plant& plant, const RunOptions& options, const TorqueSource& torque,
                      const SampleSink& sink) {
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
  r.metrics.sample(plant);
  for (long k = 0; k < periods; ++k) {
    Sample s;
    s.t_s = plant.time_s();
    s.x = plant.state();
    s.u_nm = torque(s.t_s, s.x);
    s.contact = plant.contact();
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
  return "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,contact,F_normal,F_t";
}

void write_csv_row(std::ostream& out, const Sample& s) {
  // Shortest round-trip text per value (std::to_chars): exact and several times faster than
  // iostream formatting, which dominated long runs with --csv.
  std::array<char, 13 * 26> buf{};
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
  *p++ = '\n';
  out.write(buf.data(), p - buf.data());
}

}  // namespace rigdrive::plant
