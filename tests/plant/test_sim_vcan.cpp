// rigdrive-sim run on real vcan against a scripted CANopen master (this test): boot-up, NMT
// start, the CiA 402 enable sequence, then SYNC / sensor TPDOs / torque RPDO for 2 s, in
// lock-step and in real time. Checks: no missing PDO, and every decoded sensor value equals the
// simulator's recorded truth (--csv) within the documented quantisation. Function, not timing.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "vcan_env.hpp"

namespace rigdrive::hal {
namespace {

using test::ms;
constexpr NodeIds kIds{};

struct Row {
  double t, rho, theta, phi, alpha, rho_dot, theta_dot, phi_dot, alpha_dot, u;
};

std::vector<Row> read_csv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  EXPECT_EQ(line.rfind("t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u", 0), 0u)
      << line;
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> v;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    if (v.size() < 10) break;
    rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9]});
  }
  return rows;
}

struct Cycle {
  bool have_t1 = false, have_t2 = false, have_enc = false, have_disp = false;
  DriveTpdo1 t1;
  DriveTpdo2 t2;
  EncoderTpdo enc;
  DisplacementTpdo disp;
  bool complete() const { return have_t1 && have_t2 && have_enc && have_disp; }
};

class SimProcess {
 public:
  SimProcess(const std::vector<std::string>& args, const std::string& log) {
    EXPECT_EQ(::access(RIGDRIVE_SIM_BIN, X_OK), 0)
        << "simulator binary missing: " << RIGDRIVE_SIM_BIN;
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
      }
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(RIGDRIVE_SIM_BIN));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(RIGDRIVE_SIM_BIN, argv.data());
      _exit(127);
    }
  }
  // SIGTERM, then the exit status (-1 if it had to be killed).
  int stop() {
    if (pid_ <= 0) return -1;
    kill(pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 200; ++i) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      usleep(50'000);
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return -1;
  }
  ~SimProcess() { stop(); }

 private:
  pid_t pid_ = -1;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void store(const CanFrame& f, int k, Cycle& c, std::vector<std::pair<int, EmcyMessage>>& emcy) {
  Message m;
  if (decode(f, kIds, m) != DecodeError::ok) return;
  if (auto* p = std::get_if<DriveTpdo1>(&m)) c.t1 = *p, c.have_t1 = true;
  if (auto* p = std::get_if<DriveTpdo2>(&m)) c.t2 = *p, c.have_t2 = true;
  if (auto* p = std::get_if<EncoderTpdo>(&m)) c.enc = *p, c.have_enc = true;
  if (auto* p = std::get_if<DisplacementTpdo>(&m)) c.disp = *p, c.have_disp = true;
  if (auto* p = std::get_if<EmcyMessage>(&m)) emcy.emplace_back(k, *p);
}

void run_session(bool lockstep, int period_us, int cycles) {
  const std::string tmp = testing::TempDir();
  const std::string tag = lockstep ? "lockstep" : "realtime";
  const std::string csv = tmp + "sim_truth_" + tag + ".csv";
  const std::string log = tmp + "sim_" + tag + ".log";
  const std::string cfg = tmp + "sim_" + tag + ".json";
  std::ofstream(cfg)
      << R"({"realtime_step_us": 2000, "heartbeat_ms": 100, "rpdo_timeout_ms": 200})";

  // Master and simulator ping-pong every period. Under TCG a wake-up across virtual CPUs costs
  // milliseconds, so keep both on one CPU (the child inherits the mask); harmless natively.
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(std::max(0, sched_getcpu()), &one);
  sched_setaffinity(0, sizeof one, &one);

  uint32_t ids[16];
  auto bus = test::open_vcan(std::vector<uint32_t>(ids, ids + master_receive_ids(kIds, ids)));
  ASSERT_TRUE(bus);
  // The scripted master speaks the fixed layout (no SDO boot).
  std::vector<std::string> args = {
      "run", "--bus",       test::vcan_interface(),    "--config",      cfg, "--csv",
      csv,   "--period-us", std::to_string(period_us), "--fixed-layout"};
  if (lockstep) args.push_back("--lockstep");
  SimProcess sim(args, log);

  // Boot-up of the three nodes (the simulator may take seconds to start under emulation).
  int boot_ups = 0;
  CanFrame f;
  const int64_t boot_deadline = monotonic_now_ns() + ms(30'000);
  while (boot_ups < 3 && monotonic_now_ns() < boot_deadline) {
    if (bus->receive(f, monotonic_now_ns() + ms(200)) != ReceiveResult::frame) continue;
    Message m;
    if (decode(f, kIds, m) == DecodeError::ok) {
      if (auto* h = std::get_if<HeartbeatMessage>(&m); h && h->state == NmtState::boot_up)
        ++boot_ups;
    }
  }
  ASSERT_EQ(boot_ups, 3) << "simulator log:\n" << slurp(log);
  ASSERT_EQ(bus->send(encode(NmtMessage{NmtCommand::start, kNmtAllNodes})), SendResult::ok);

  std::vector<Cycle> got(static_cast<size_t>(cycles));
  std::vector<std::pair<int, EmcyMessage>> emcy;
  uint16_t cw = 0;
  uint16_t statusword = cia402::statusword_for(cia402::State::switch_on_disabled);
  int enabled_at = -1;
  const int16_t torque = scaling::torque_nm_to_permille(0.0102);  // Table I motor torque
  std::vector<int16_t> commanded(static_cast<size_t>(cycles), 0);
  int64_t next = monotonic_now_ns() + ms(50);  // let NMT start settle
  for (int k = 0; k < cycles; ++k) {
    if (!lockstep) {
      const timespec ts{static_cast<time_t>(next / 1'000'000'000),
                        static_cast<long>(next % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    } else if (k == 0) {
      usleep(50'000);
    }
    ASSERT_EQ(bus->send(encode(SyncMessage{static_cast<uint8_t>(k % 240 + 1)})), SendResult::ok);
    if (k % 100 == 0) bus->send(encode(HeartbeatMessage{kIds.master, NmtState::operational}));
    // Collect this SYNC's four TPDOs (generous deadline: the guest is slow, not the protocol).
    Cycle& c = got[static_cast<size_t>(k)];
    const int64_t deadline =
        monotonic_now_ns() + (lockstep ? ms(5000) : ms(3 * period_us / 1000 + 500));
    while (!c.complete() && bus->receive(f, deadline) == ReceiveResult::frame) store(f, k, c, emcy);
    if (c.have_t1) statusword = c.t1.statusword;
    cw = cia402::next_controlword(statusword, cia402::Goal::operation_enabled, cw);
    const bool enabled =
        cia402::state_from_statusword(statusword) == cia402::State::operation_enabled;
    if (enabled && enabled_at < 0) enabled_at = k;
    commanded[static_cast<size_t>(k)] = enabled ? torque : int16_t{0};
    ASSERT_EQ(bus->send(encode(DriveRpdo{cw, commanded[static_cast<size_t>(k)]}, kIds)),
              SendResult::ok);
    next += static_cast<int64_t>(period_us) * 1000;
  }
  // Late frames of the last cycle are still in the queue in real time; nothing else expected.
  const int rc = sim.stop();
  EXPECT_EQ(rc, 0) << slurp(log);

  int missing = 0;
  for (const auto& c : got) missing += !c.complete();
  EXPECT_EQ(missing, 0) << "cycles without all four TPDOs";
  EXPECT_GE(enabled_at, 0) << "the drive never reached operation enabled";
  EXPECT_LT(enabled_at, 10);
  for (const auto& [k, e] : emcy) {
    ADD_FAILURE() << "EMCY 0x" << std::hex << e.error_code << " from node 0x" << int{e.node}
                  << std::dec << " in cycle " << k;
  }

  const auto rows = read_csv(csv);
  ASSERT_EQ(rows.size(), static_cast<size_t>(cycles)) << slurp(log);
  const double q_angle = 0.5 * scaling::kRadPerCount + 1e-12;  // documented: half a count
  const double q_disp = 0.5e-9 + 1e-15;                        // half a nanometre
  int checked = 0;
  for (int k = 0; k < cycles; ++k) {
    const Cycle& c = got[static_cast<size_t>(k)];
    const Row& r = rows[static_cast<size_t>(k)];
    if (!c.complete()) continue;
    ++checked;
    EXPECT_NEAR(scaling::counts_to_rad(c.enc.position_counts), r.theta, q_angle) << k;
    EXPECT_NEAR(scaling::counts_per_s_to_radps(c.enc.velocity_counts_per_s), r.theta_dot, q_angle)
        << k;
    EXPECT_NEAR(scaling::counts_to_rad(c.t1.position_counts), r.alpha, q_angle) << k;
    EXPECT_NEAR(scaling::counts_per_s_to_radps(c.t2.velocity_counts_per_s), r.alpha_dot, q_angle)
        << k;
    EXPECT_NEAR(scaling::nm_to_metres(c.disp.x_nm), r.rho * std::cos(r.theta + r.phi), q_disp) << k;
    EXPECT_NEAR(scaling::nm_to_metres(c.disp.y_nm), r.rho * std::sin(r.theta + r.phi), q_disp) << k;
    if (lockstep) {
      // Exactly one period of simulated time per SYNC.
      EXPECT_NEAR(r.t, k * period_us * 1e-6, 1e-9) << k;
      // The torque held after SYNC k is the one commanded in answer to it (zero-order hold).
      EXPECT_NEAR(r.u, scaling::permille_to_torque_nm(commanded[static_cast<size_t>(k)]), 1e-12)
          << k;
      if (k > 0) {
        EXPECT_EQ(c.t2.torque_permille, commanded[static_cast<size_t>(k - 1)]) << k;
      }
    } else if (k > 0) {
      EXPECT_GT(r.t, rows[static_cast<size_t>(k - 1)].t) << k;
    }
  }
  EXPECT_EQ(checked, cycles);
  // Physics sanity on the recorded truth: the motor torque spun the rotor up (alpha_dot > 0).
  EXPECT_GT(rows.back().alpha_dot, 0.0);
  if (testing::Test::HasFailure()) std::cerr << "simulator log (" << tag << "):\n" << slurp(log);
}

// Talks to the simulator's --control socket: one command line, one reply line.
std::string control(const std::string& path, const std::string& line) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
  std::string reply;
  for (int i = 0; i < 100; ++i) {  // the socket appears once the simulator is up
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
      const std::string msg = line + "\n";
      if (::write(fd, msg.data(), msg.size()) != static_cast<ssize_t>(msg.size())) break;
      char c;
      while (::read(fd, &c, 1) == 1 && c != '\n') reply += c;
      break;
    }
    usleep(50'000);
  }
  ::close(fd);
  return reply;
}

// Run-time faults over the control socket, a command-line fault, and malformed frames on the bus.
TEST(VcanSim, FaultsFromCommandLineAndControlSocketMalformedFramesIgnored) {
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(std::max(0, sched_getcpu()), &one);
  sched_setaffinity(0, sizeof one, &one);
  const std::string tmp = testing::TempDir();
  const std::string sock = tmp + "sim_control.sock";
  const std::string log = tmp + "sim_faults.log";
  uint32_t ids[16];
  auto bus = test::open_vcan(std::vector<uint32_t>(ids, ids + master_receive_ids(kIds, ids)));
  ASSERT_TRUE(bus);
  SimProcess sim({"run", "--bus", test::vcan_interface(), "--lockstep", "--fixed-layout",
                  "--control", sock, "--fault", "0.02:freeze displacement"},
                 log);
  ASSERT_EQ(control(sock, "status").rfind("t=0 drive=switch-on-disabled", 0), 0u) << slurp(log);
  EXPECT_EQ(control(sock, "heartbeat all on"), "ok");
  EXPECT_NE(control(sock, "explode now").find("error: unknown fault command 'explode'"),
            std::string::npos);
  ASSERT_EQ(bus->send(encode(NmtMessage{NmtCommand::start, kNmtAllNodes})), SendResult::ok);
  usleep(100'000);

  std::vector<Cycle> got;
  std::vector<std::pair<int, EmcyMessage>> emcy;
  CanFrame f;
  for (int k = 0; k < 100; ++k) {
    if (k == 50) {
      EXPECT_EQ(control(sock, "freeze encoder"), "ok");
      CanFrame bad = encode(DriveRpdo{0x0F, 0}, kIds);
      bad.dlc = 3;  // malformed RPDO
      ASSERT_EQ(bus->send(bad), SendResult::ok);
      CanFrame nmt = encode(NmtMessage{});
      nmt.data[0] = 0x42;  // no such NMT command
      ASSERT_EQ(bus->send(nmt), SendResult::ok);
    }
    ASSERT_EQ(bus->send(encode(SyncMessage{static_cast<uint8_t>(k % 240 + 1)})), SendResult::ok);
    Cycle c;
    const int64_t deadline = monotonic_now_ns() + ms(5000);
    while (!c.complete() && bus->receive(f, deadline) == ReceiveResult::frame) store(f, k, c, emcy);
    ASSERT_TRUE(c.complete()) << "cycle " << k << "\n" << slurp(log);
    got.push_back(c);
  }
  EXPECT_NE(control(sock, "status").find("encoder=operational,frozen"), std::string::npos);
  EXPECT_EQ(sim.stop(), 0);
  // Displacement frozen from t = 0.02 s (SYNC 20) on; it moved before (the rotor is released
  // at 19 mm and pulled towards rho0).
  EXPECT_NE(got[0].disp.x_nm, got[19].disp.x_nm);
  for (int k = 21; k < 100; ++k) EXPECT_EQ(got[k].disp.x_nm, got[20].disp.x_nm) << k;
  // The encoder froze at run time, after SYNC 49.
  for (int k = 51; k < 100; ++k) EXPECT_EQ(got[k].enc.position_counts, got[50].enc.position_counts);
  EXPECT_NE(slurp(log).find("rejected_frames 2"), std::string::npos) << slurp(log);
}

TEST(VcanSim, LockstepTwoSecondsNoMissingPdoValuesMatchTruth) {
  run_session(true, 1000, 2000);
}

TEST(VcanSim, RealTimeTwoSecondsNoMissingPdoValuesMatchTruth) {
  run_session(false, 10000, 200);
}

}  // namespace
}  // namespace rigdrive::hal
