// study_rigs: issue 21's items 4 and 5 where they are not met yet (docs/rigs.md): the shipped
// controller's tracking on the rig files listed in tracking_not_met(), and a family of 100 rigs
// drawn log-uniformly over three decades of I1, I2 and K_tor (the torque limit scaled with the
// rig's torque scale, torsion only, T = 20 ms): each must be designed and track (<= 3 % of the
// reference) or be refused naming the torsion mode and the longest period that holds, and then
// hold and track there. Prints every miss; exit 1 when any criterion fails. Not a CI test while
// it fails (docs/rigs.md, "Where this stands").
//   build/tests/plant/study_rigs
#include <algorithm>
#include <random>

#include "rig_tracking.hpp"

using namespace rigdrive::test;

int main() {
  int failed = 0;
  for (const auto& p : tracking_not_met()) {
    const std::string rig = kConfigDir + "/rigs/" + p.file;
    for (const double t : p.periods_s) {
      const Tracking c = track(rig, shipped(), t, p.duration_s);
      const Tracking pid = track(rig, {"--controller", "pid"}, t, p.duration_s);
      std::printf(
          "%-20s T %5.3f s: shipped alpha' %.3f %% theta' %.3f %% at limit %.2f %%; pid "
          "%.3f %% / %.3f %%\n",
          p.file, t, 100 * c.alpha_err, 100 * c.theta_err, 100 * c.at_limit, 100 * pid.alpha_err,
          100 * pid.theta_err);
      if (c.code != 0 || c.alpha_err > 0.03 || c.theta_err > 0.03) ++failed;
    }
  }

  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> decade(-1.5, 1.5);
  const std::string dir =
      std::filesystem::temp_directory_path() / ("rigdrive-family-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  int held = 0, refused = 0;
  const rigdrive::rig::Rig paper;
  const double w_paper = rigdrive::rig::torsion_mode_rad_s(paper);
  for (int i = 0; i < 100; ++i) {
    rigdrive::rig::Rig r;
    r.lateral = false;
    r.model.I1_kgm2 = paper.model.I1_kgm2 * std::pow(10.0, decade(rng));
    r.model.I2_kgm2 = paper.model.I2_kgm2 * std::pow(10.0, decade(rng));
    r.model.K_tor_nm_per_rad = paper.model.K_tor_nm_per_rad * std::pow(10.0, decade(rng));
    const double w = rigdrive::rig::torsion_mode_rad_s(r);
    const double inertia =
        rigdrive::rig::drive_inertia_kgm2(r) / rigdrive::rig::drive_inertia_kgm2(paper);
    r.torque_limit_nm = paper.torque_limit_nm * inertia * (w / w_paper);
    r.slew_limit_nm_per_s = paper.slew_limit_nm_per_s * inertia * (w / w_paper) * (w / w_paper);
    const std::string file = dir + "/rig" + std::to_string(i) + ".json";
    std::ofstream(file) << rigdrive::rig::to_json(r).dump(2);
    // 20 s of the paper's rig in its own time: at least 20 s, more for a slow string.
    const double duration = 20.0 * std::max(1.0, w_paper / w);
    const Tracking c = track(file, shipped(), 0.02, duration);
    if (c.code == 0) {
      ++held;
      if (!(c.alpha_err <= 0.03)) {
        std::printf(
            "rig %d (w_t %.4g rad/s, I1 %.4g, I2 %.4g, K_tor %.4g): error %.3g of the reference\n",
            i, w, r.model.I1_kgm2, r.model.I2_kgm2, r.model.K_tor_nm_per_rad, c.alpha_err);
        ++failed;
      }
      if (!(c.theta_err <= 0.03)) {
        std::printf(
            "rig %d (w_t %.4g rad/s, I1 %.4g, I2 %.4g, K_tor %.4g): error %.3g of the reference\n",
            i, w, r.model.I1_kgm2, r.model.I2_kgm2, r.model.K_tor_nm_per_rad, c.theta_err);
        ++failed;
      }
      continue;
    }
    ++refused;
    if (c.code != 2) {
      std::printf("rig %d: exit %d: %s\n", i, c.code, c.err.c_str());
      ++failed;
      continue;
    }
    if (c.err.find("torsion mode") == std::string::npos) {
      std::printf("rig %d: the refusal does not name the torsion mode\n", i);
      ++failed;
    }
    const auto at = c.err.find("holds up to T = ");
    if (at == std::string::npos) {
      std::printf("rig %d: no longest period named: %s\n", i, c.err.c_str());
      ++failed;
      continue;
    }
    const double longest_ms = std::stod(c.err.substr(at + 16));
    const Tracking again = track(file, shipped(), longest_ms * 1e-3, duration);
    if (again.code != 0) {
      std::printf("rig %d: refused at its own longest period %g ms: %s\n", i, longest_ms,
                  again.err.c_str());
      ++failed;
      continue;
    }
    if (!(again.alpha_err <= 0.03)) {
      std::printf(
          "rig %d (w_t %.4g rad/s, I1 %.4g, I2 %.4g, K_tor %.4g): error %.3g of the reference\n", i,
          w, r.model.I1_kgm2, r.model.I2_kgm2, r.model.K_tor_nm_per_rad, again.alpha_err);
      ++failed;
    }
  }
  std::printf("100 drawn rigs at 20 ms: %d designed, %d refused\n", held, refused);
  std::filesystem::remove_all(dir);
  std::printf("%d criteria missed\n", failed);
  return failed == 0 ? 0 : 1;
}
