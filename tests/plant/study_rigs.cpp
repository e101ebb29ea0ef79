// study_rigs: issue 21's item 4 where it is not met yet (docs/rigs.md): the shipped
// controller's tracking on the rig files listed in tracking_not_met(), against pid's. Prints
// every figure; exit 1 when any misses 3 %. Not a CI test while it does.
//   build/tests/plant/study_rigs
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

  std::printf("%d criteria missed\n", failed);
  return failed == 0 ? 0 : 1;
}
