// The bit-rock load on the bus (issue 14 item 2): the simulator's bus loop applies timed model
// changes (--set-at, a scenario's set_at) at the same sample as offline and a run-time
// "set NAME=VALUE" command at once, and the CSV's T_bit column is the bit torque the model
// applies. Host-only: BusSimulator over the in-process lock-step bus, the test playing the master
// (SYNC only; the drive stays disabled, the bit slips on its initial speed).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/inproc_bus.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace rp = rigdrive::plant;
namespace hal = rigdrive::hal;

namespace {

// The law, written here independently of plant_sim/src/bit_rock.cpp.
double slip_torque_nm(double wob_n, double theta_dot) {
  const double mu_s = 0.8, mu_c = 0.5, gamma = 0.9, radius_m = 0.01;
  return wob_n * radius_m * (mu_c + (mu_s - mu_c) * std::exp(-gamma * std::abs(theta_dot))) *
         (theta_dot > 0 ? 1.0 : -1.0);
}

std::vector<std::vector<double>> parse_rows(const std::string& csv, std::string& header) {
  std::istringstream in(csv);
  std::getline(in, header);
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::istringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

TEST(BusSimScenario, TimedAndRunTimeWobChangesReachTheBitTorque) {
  rp::BusSimConfig cfg;
  cfg.lockstep = true;
  cfg.period_ns = 1'000'000;
  for (const auto& [name, v] :
       std::vector<std::pair<const char*, double>>{{"K_tor", 1.0},
                                                   {"bit_wob_n", 5},
                                                   {"bit_radius_m", 0.01},
                                                   {"bit_mu_static", 0.8},
                                                   {"bit_mu_coulomb", 0.5},
                                                   {"bit_gamma_s_per_rad", 0.9}}) {
    ASSERT_FALSE(rp::set_param(cfg.params, name, v).has_value()) << name;
  }
  cfg.x0 << 0.019, 0, 0, 0, 0, 2.0, 0, 2.0;  // string turning at 2 rad/s, the bit slipping
  rp::TimedParam step;
  ASSERT_FALSE(rp::parse_timed_param("0.05:bit_wob_n=6.5", cfg.params, step).has_value());
  cfg.param_changes.push_back(step);

  hal::InProcessBus::Options bo;
  bo.lockstep = true;
  hal::InProcessBus bus(bo);
  std::ostringstream csv;
  csv.precision(17);
  csv << rp::csv_header() << '\n';
  rp::BusSimulator sim(cfg, bus.nodes(), &csv);
  std::string set_reply, bad_reply;
  std::atomic<bool> done{false};
  std::thread t([&] {
    (void)sim.run([&](int64_t now) {
      if (set_reply.empty() && sim.plant().time_s() >= 0.1 - 1e-9) {
        bad_reply = sim.control_command("set bit_wob_n=-1", now);
        set_reply = sim.control_command("set bit_wob_n=8", now);
      }
      return !done.load();
    });
  });
  hal::CanFrame f;
  for (int k = 0; k < 150; ++k) {
    ASSERT_EQ(bus.master().send(hal::encode(hal::SyncMessage{0})), hal::SendResult::ok);
    while (bus.master().receive(f, hal::monotonic_now_ns() + 2'000'000) ==
           hal::ReceiveResult::frame) {
    }
  }
  done = true;
  sim.request_stop();
  bus.master().close();
  t.join();

  EXPECT_NE(bad_reply.find("error: set"), std::string::npos) << bad_reply;
  ASSERT_EQ(set_reply.rfind("ok set bit_wob_n=8", 0), 0u) << set_reply;
  const double t_set = std::stod(set_reply.substr(set_reply.find("at t=") + 5));
  EXPECT_NEAR(t_set, 0.1, 2e-3);

  std::string header;
  const auto rows = parse_rows(csv.str(), header);
  ASSERT_EQ(header, std::string(rp::csv_header()));
  ASSERT_GE(rows.size(), 140u);
  const int kT = 0, kThetaDot = 6, kTbit = 13;
  int checked[3] = {0, 0, 0};
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 14u);
    const double t_s = r[kT];
    if (std::abs(t_s - t_set) < 1e-9) continue;      // that row was sampled before the command
    if (!(std::abs(r[kThetaDot]) > 0.05)) continue;  // slipping rows only
    const int phase = t_s < 0.05 - 1e-9 ? 0 : (t_s < t_set ? 1 : 2);
    const double wob = phase == 0 ? 5.0 : (phase == 1 ? 6.5 : 8.0);
    EXPECT_NEAR(r[kTbit], slip_torque_nm(wob, r[kThetaDot]), 1e-12) << "t=" << t_s;
    ++checked[phase];
  }
  // The step applies at the sample of t = 0.05 s, exactly as offline's --set-at.
  EXPECT_GE(checked[0], 40);
  EXPECT_GE(checked[1], 40);
  EXPECT_GE(checked[2], 40);
}
