// rigdrive-sim offline runs on a rig file and the tracking errors of issue 21's item 4, measured
// from the per-period CSV: shared by test_rigs (CI) and study_rigs (the family study).
#pragma once

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "commands.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "shipped_controller.hpp"

namespace rigdrive::test {

namespace rp = rigdrive::plant;
namespace fs = std::filesystem;

inline const std::string kConfigDir = RIGDRIVE_CONFIG_DIR;

struct Tracking {
  int code = -1;
  std::string err;
  double alpha_err = 0.0, theta_err = 0.0;  // rms after the first 20 %, fraction of the reference
  double at_limit = 0.0;                    // fraction of those periods with |u| at the limit
  long impacts = -1;
};

inline std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

// rigdrive-sim offline on a rig with a controller; errors measured from the per-period CSV.
inline Tracking track(const std::string& rig_path, const std::vector<std::string>& controller,
                      double period_s, double duration_s,
                      const std::vector<std::string>& extra = {}) {
  const std::string csv =
      fs::temp_directory_path() / ("rigdrive-rigs-" + std::to_string(::getpid()) + ".csv");
  std::vector<std::string> args{"--rig",
                                rig_path,
                                "--dt-control",
                                num(period_s),
                                "--duration",
                                num(duration_s),
                                "--csv",
                                csv,
                                "--controller-set",
                                "period_s=" + num(period_s)};
  args.insert(args.begin(), controller.begin(), controller.end());
  args.insert(args.end(), extra.begin(), extra.end());
  std::ostringstream out, err;
  Tracking t;
  t.code = rp::app::offline_command(args, out, err);
  t.err = err.str();
  if (t.code != 0) return t;
  rigdrive::rig::Rig rig;
  if (auto e = rigdrive::rig::load_rig_file(rig_path, rig)) {
    t.code = -2;
    t.err = *e;
    return t;
  }
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,...
  std::vector<std::array<double, 3>> rows;  // theta_dot, alpha_dot, u
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::istringstream l(line);
    for (std::string cell; std::getline(l, cell, ',');) v.push_back(std::stod(cell));
    if (v.size() >= 10) rows.push_back({v[6], v[8], v[9]});
  }
  fs::remove(csv);
  const double ref = rig.ref_speed_rad_s;
  const std::size_t first = rows.size() / 5;
  double sa = 0.0, st = 0.0, n_lim = 0.0;
  for (std::size_t i = first; i < rows.size(); ++i) {
    st += (rows[i][0] - ref) * (rows[i][0] - ref);
    sa += (rows[i][1] - ref) * (rows[i][1] - ref);
    if (std::abs(rows[i][2]) >= rig.torque_limit_nm * (1.0 - 1e-9)) n_lim += 1.0;
  }
  const double n = static_cast<double>(rows.size() - first);
  t.alpha_err = std::sqrt(sa / n) / ref;
  t.theta_err = std::sqrt(st / n) / ref;
  t.at_limit = n_lim / n;
  std::istringstream o(out.str());
  for (std::string name; std::getline(o, line);) {
    std::istringstream l(line);
    double value = 0.0;
    if (l >> name >> value && name == "impacts") t.impacts = static_cast<long>(value);
  }
  return t;
}

inline std::vector<std::string> shipped() {
  return rigdrive::test::shipped_controller(kConfigDir + "/rigdrive.json").args;
}

struct Preset {
  const char* file;
  std::vector<double> periods_s;
  double duration_s;
};

// Shipped rig files whose item-4 tracking is not met yet, with the reason; study_rigs measures
// them and docs/rigs.md gives the figures (the stick-slip goal on the soft rig is
// test_stick_slip's).
inline const std::vector<Preset>& tracking_not_met() {
  // paper-lab-soft: theta' error 5.2-5.4 % of the reference with no bit torque (the softer
  // string's twist oscillation against the rotor's whirl), alpha' 2.9-3.3 %.
  static const std::vector<Preset> p{{"paper-lab-soft.json", {0.001, 0.005, 0.02}, 20.0}};
  return p;
}

inline const std::vector<Preset>& presets() {
  static const std::vector<Preset> p{{"paper-lab.json", {0.001, 0.005, 0.02}, 20.0},
                                     {"heavy-lab.json", {0.001, 0.005, 0.02}, 20.0},
                                     {"field-3km.json", {0.01, 0.02, 0.05}, 120.0}};
  return p;
}

}  // namespace rigdrive::test
