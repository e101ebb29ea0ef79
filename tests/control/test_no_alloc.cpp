// step() performs no heap allocation: every malloc (which operator new and Eigen's dynamic
// matrices both end in) and every operator new is counted while the controllers run.
// Under AddressSanitizer malloc cannot be interposed; then only operator new is counted.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "alloc_counter.hpp"
#include "rigdrive/control/controller.hpp"

namespace rc = rigdrive::control;

namespace {
long count_allocs_during(const std::function<void()>& f) {
  rigdrive::test::CountAllocations count;
  f();
  return count.stop();
}
}  // namespace

TEST(NoAlloc, CounterSeesAllocations) {
  // The hook must be able to fail: a vector and an Eigen dynamic matrix are both seen.
  const long n = count_allocs_during([] {
    std::vector<double> v(100, 1.0);
    Eigen::MatrixXd m = Eigen::MatrixXd::Ones(20, 20);
    ASSERT_GT(v[3] + m(2, 2), 0.0);
  });
  EXPECT_GE(n, 1);
}

TEST(NoAlloc, StepNeverAllocates) {
  for (const auto& name : rc::controller_names()) {
    rc::ControllerSettings s;
    s.loop_check = false;  // every controller, checked or not
    s.setpoints = {{1.0, 1.0}, {2.0, 0.2}};
    s.ref_accel_rad_s2 = 0.5;
    auto ctl = rc::make_controller(name, s);
    ASSERT_NE(ctl, nullptr) << name;
    rc::StateVec x = rc::StateVec::Zero();
    x(0) = 0.019;
    double sum = 0.0;
    const long n = count_allocs_during([&] {
      for (int k = 0; k < 5000; ++k) {
        const double t = k * 1e-3;
        x(1) = 0.4 * t;
        x(3) = 0.5 * t + 0.01 * std::sin(40 * t);
        x(5) = 0.4;
        x(7) = 0.5 + 0.4 * std::cos(40 * t);
        x(0) = 0.019 + 0.0005 * std::sin(6 * t);
        rc::ControlInput in{t, x};
        if (k % 997 == 0) in.x(2) = std::numeric_limits<double>::quiet_NaN();  // fault path
        const rc::ControlOutput o = ctl->step(in);
        sum += o.torque_nm + ctl->theta_f_norm() + (ctl->theta_in_bound() ? 1.0 : 0.0);
      }
      ctl->reset();
    });
    EXPECT_EQ(n, 0) << name << " allocated in step()/reset()";
    EXPECT_TRUE(std::isfinite(sum));
  }
}
