// Stuck-sensor detection (StuckSensorMonitor): a reading repeated bit for bit while the rig turns
// is stuck after exactly K repeats; a section that stands still, a missing sample, a live sensor
// and a reading that changes by one count are not.
#include <gtest/gtest.h>

#include <array>

#include "rigdrive/daemon/plausibility.hpp"

namespace rd = rigdrive::daemon;
using Reading = std::array<double, 2>;

namespace {
constexpr int kK = 10;
constexpr int kDrive = rd::StuckSensorMonitor::kDrive;
constexpr int kEncoder = rd::StuckSensorMonitor::kEncoder;
constexpr int kProbes = rd::StuckSensorMonitor::kDisplacement;

rd::StuckSensorMonitor monitor(int k = kK) {
  return rd::StuckSensorMonitor(rd::PlausibilitySettings{k, 0.05});
}

// A rig turning at `speed` rad/s sampled every 20 ms: drive and encoder {position, velocity},
// probes moving along a line.
struct Turning {
  double speed = 0.5;
  int k = 0;
  Reading drive() const { return {speed * 0.02 * k, speed}; }
  Reading encoder() const { return {speed * 0.02 * k + 0.001, speed}; }
  Reading probes() const { return {0.01 + 1e-6 * k, 0.002 - 1e-6 * k}; }
};

// Runs `n` samples of the turning rig with one sensor replaced by `fixed`; returns the first
// sample (1-based) at which the mask is non-zero, 0 if never; `mask` gets that mask.
int run_with_fixed(rd::StuckSensorMonitor& m, Turning& rig, int sensor, const Reading& fixed, int n,
                   uint8_t& mask) {
  for (int i = 1; i <= n; ++i, ++rig.k) {
    Reading d = rig.drive(), e = rig.encoder(), p = rig.probes();
    if (sensor == kDrive) d = fixed;
    if (sensor == kEncoder) e = fixed;
    if (sensor == kProbes) p = fixed;
    mask = m.update(&d, &e, &p);
    if (mask != 0) return i;
  }
  return 0;
}
}  // namespace

TEST(StuckSensor, LiveSensorsOnATurningRigAreNeverStuck) {
  auto m = monitor();
  Turning rig;
  uint8_t mask = 0;
  EXPECT_EQ(run_with_fixed(m, rig, -1, {}, 1000, mask), 0);
}

TEST(StuckSensor, EachFrozenSensorIsStuckAfterExactlyKRepeats) {
  for (const int sensor : {kDrive, kEncoder, kProbes}) {
    auto m = monitor();
    Turning rig;
    uint8_t mask = 0;
    ASSERT_EQ(run_with_fixed(m, rig, -1, {}, 50, mask), 0);
    // Frozen: the last live reading (sample k - 1) comes again and again.
    --rig.k;
    const Reading last = sensor == kDrive     ? rig.drive()
                         : sensor == kEncoder ? rig.encoder()
                                              : rig.probes();
    ++rig.k;
    EXPECT_EQ(run_with_fixed(m, rig, sensor, last, 5 * kK, mask), kK) << "sensor " << sensor;
    EXPECT_EQ(mask, 1u << sensor) << "sensor " << sensor;
    EXPECT_EQ(m.unchanged_run(sensor), static_cast<uint32_t>(kK));
    EXPECT_EQ(m.moving_run(sensor), static_cast<uint32_t>(kK));
  }
}

TEST(StuckSensor, ASectionStandingStillIsNotStuck) {
  // Velocity 0 and a constant position: a stick phase, or the rig at rest. Not evidence.
  auto m = monitor();
  const Reading still{1.0, 0.0}, probes{0.019, 0.0};
  for (int i = 0; i < 100; ++i) EXPECT_EQ(m.update(&still, &still, &probes), 0) << i;
  EXPECT_EQ(m.unchanged_run(kEncoder), 99u);  // unchanged, but never while turning
  EXPECT_EQ(m.moving_run(kEncoder), 0u);
}

TEST(StuckSensor, FrozenProbesNeedTheDriveToTurn) {
  // Probes constant: stuck only while the drive reports the rotor turning.
  auto m = monitor();
  const Reading probes{0.019, 0.0}, encoder{0.0, 0.0};
  const Reading drive_still{2.0, 0.0};
  for (int i = 0; i < 3 * kK; ++i) ASSERT_EQ(m.update(&drive_still, &encoder, &probes), 0);
  // The rotor starts turning (0.2 rad/s): K more identical probe samples make them stuck.
  int stuck_at = 0;
  for (int i = 1; i <= 3 * kK && stuck_at == 0; ++i) {
    const Reading drive{2.0 + 0.004 * i, 0.2};
    if (m.update(&drive, &encoder, &probes) == 1u << kProbes) stuck_at = i;
  }
  EXPECT_EQ(stuck_at, kK);
}

TEST(StuckSensor, MissingSamplesNeitherExtendNorEndARun) {
  auto m = monitor();
  const Reading frozen{3.0, 0.5};
  Turning rig;
  int samples = 0;
  for (int cycle = 0; cycle < 100; ++cycle, ++rig.k) {
    const Reading d = rig.drive(), p = rig.probes();
    const bool fresh = cycle % 3 != 2;  // every third PDO lost
    const uint8_t mask = m.update(&d, fresh ? &frozen : nullptr, &p);
    if (fresh) ++samples;
    // The first fresh sample starts the run; each later one extends it.
    if (fresh && samples - 1 >= kK) {
      EXPECT_EQ(mask, 1u << kEncoder) << cycle;
      break;
    }
    EXPECT_EQ(mask, 0) << cycle;
  }
  EXPECT_EQ(samples - 1, kK);
}

TEST(StuckSensor, OneCountOfChangeEndsTheRun) {
  auto m = monitor();
  Reading e{5.0, 0.5};
  const Reading d{1.0, 0.5};  // the drive itself is also constant: it is stuck too, see below
  const Reading p{0.01, 0.0};
  for (int i = 0; i < kK; ++i) (void)m.update(&d, &e, &p);
  e[0] += 6e-6;  // one count of 2^20 per revolution
  EXPECT_EQ(m.update(&d, &e, &p) & (1u << kEncoder), 0u);
  EXPECT_EQ(m.unchanged_run(kEncoder), 0u);
  EXPECT_EQ(m.unchanged_run(kDrive), static_cast<uint32_t>(kK));
}

TEST(StuckSensor, OffWhenKIsZeroAndClearedByReset) {
  auto off = monitor(0);
  const Reading d{1.0, 0.5};
  for (int i = 0; i < 100; ++i) EXPECT_EQ(off.update(&d, &d, &d), 0);
  auto m = monitor();
  for (int i = 0; i <= kK; ++i) (void)m.update(&d, nullptr, nullptr);
  EXPECT_EQ(m.stuck_mask(), 1u << kDrive);
  m.reset();
  EXPECT_EQ(m.stuck_mask(), 0);
  EXPECT_EQ(m.update(&d, nullptr, nullptr), 0);  // a fresh run starts
}
