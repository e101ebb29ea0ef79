// rigdrived's Θ persistence under injected faults, at the daemon level (issue 10,
// docs/reliability.md §4): the daemon itself SIGKILLed 50 times at random moments while it saves
// Θ every 10 ms, and its state directory on a full and on a read-only filesystem while it runs.
// The persistence code is covered natively by tests/daemon/test_persistence_faults.cpp; here the
// real daemon runs, over its embedded simulator bus (--bus sim, lock-step, RUNNING, Θ adapting):
// the bus plays no part in persistence, and 50 restarts cost seconds here rather than minutes in
// the emulated vcan guest.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <sys/mount.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "daemon_fixture.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using rigdrive::test::make_temp_dir;
using rigdrive::test::Rigdrived;
using Clock = std::chrono::steady_clock;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int count_lines_with(const std::string& text, const std::string& what) {
  int n = 0;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);)
    if (line.find(what) != std::string::npos) ++n;
  return n;
}

// FNV-1a 64 over the raw bytes of the doubles, Θ_f then Θ_g: the file format's checksum
// (docs/daemon.md "Persistence of Θ"), computed here independently of the daemon's code. The
// format's offset basis is 1469598103934665603, not the FNV standard's 14695981039346656037
// (a digit short; kept by the format, see docs/daemon.md).
std::string fnv1a64_hex(const std::vector<double>& f, const std::vector<double>& g) {
  uint64_t h = 1469598103934665603ull;
  for (const auto* v : {&f, &g}) {
    const auto* p = reinterpret_cast<const unsigned char*>(v->data());
    for (std::size_t i = 0; i < v->size() * sizeof(double); ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

// What is on disk: a complete, self-consistent theta.json (its ‖Θ_f‖), or why not.
struct OnDisk {
  bool present = false;
  bool complete = false;
  double theta_f_norm = 0;
  std::string problem;
};
OnDisk read_theta(const std::string& state) {
  OnDisk d;
  const std::string text = slurp(state + "/theta.json");
  if (!fs::exists(state + "/theta.json")) return d;
  d.present = true;
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("theta_f") || !j.contains("theta_g") ||
      !j.contains("checksum")) {
    d.problem = "not a complete JSON theta file (" + std::to_string(text.size()) + " bytes)";
    return d;
  }
  const auto f = j["theta_f"].get<std::vector<double>>();
  const auto g = j["theta_g"].get<std::vector<double>>();
  if (f.size() != 400 || g.size() != 400) {
    d.problem = "vectors of " + std::to_string(f.size()) + "/" + std::to_string(g.size());
    return d;
  }
  if (fnv1a64_hex(f, g) != j["checksum"]) {
    d.problem = "checksum mismatch";
    return d;
  }
  double s = 0;
  for (double v : f) s += v * v;
  d.theta_f_norm = std::sqrt(s);
  d.complete = true;
  return d;
}

class DaemonPersistence : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = make_temp_dir("rigdrive-persist");
    ASSERT_FALSE(dir.empty());
    state = dir + "/state";
    sock = dir + "/rigdrive.sock";
    fs::create_directories(state);
  }
  void TearDown() override {
    daemon.reset();
    (void)::umount2(state.c_str(), MNT_DETACH);  // the private tmpfs, if this test mounted one
    if (!HasFailure()) {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  }
  // --bus sim, lock-step at 1 ms, armed at start (Θ adapts while RUNNING), saving every
  // save_interval_s.
  void start_daemon(double save_interval_s) {
    const json cfg = {
        {"bus", {{"interface", "sim"}}},
        {"loop", {{"period_us", 1000}, {"start_armed", true}}},
        {"rt", {{"fifo_priority", 0}, {"lock_memory", false}}},
        {"controller", {{"name", "afhinf-nominal"}}},
        {"faults", {{"overrun_limit", 100000}, {"heartbeat_timeout_ms", 2000}}},
        {"persistence", {{"state_dir", state}, {"save_interval_s", save_interval_s}}},
        {"status", {{"socket", sock}, {"control_group", "root"}}},
    };
    log_path = dir + "/rigdrived-" + std::to_string(++lives) + ".log";
    daemon =
        std::make_unique<Rigdrived>(RIGDRIVED_BIN, dir, cfg, std::vector<std::string>{}, log_path);
  }
  // Polls every 5 ms.
  template <typename Pred>
  json wait_status(Pred pred, int timeout_ms) {
    return daemon->wait_status(pred, timeout_ms, 5);
  }
  std::string log_text() const { return slurp(log_path); }

  std::string dir, state, sock, log_path;
  int lives = 0;
  std::unique_ptr<Rigdrived> daemon;
};

// Enters a private mount namespace (a user namespace too when not root) and mounts a tmpfs of
// `size` on `dir`. The rigdrived children inherit it. Fails the test when neither root nor
// unprivileged user namespaces are available (never a skip).
::testing::AssertionResult private_tmpfs(const std::string& dir, const char* size) {
  const int flags = ::geteuid() == 0 ? CLONE_NEWNS : (CLONE_NEWUSER | CLONE_NEWNS);
  if (::unshare(flags) != 0)
    return ::testing::AssertionFailure()
           << "unshare: " << std::strerror(errno) << " (needs root or user namespaces)";
  if (::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0)
    return ::testing::AssertionFailure() << "make / private: " << std::strerror(errno);
  if (::mount("tmpfs", dir.c_str(), "tmpfs", 0, (std::string("size=") + size).c_str()) != 0)
    return ::testing::AssertionFailure() << "mount tmpfs: " << std::strerror(errno);
  return ::testing::AssertionSuccess();
}

}  // namespace

// 50 lives: start (restore), RUNNING, saving every 10 ms, SIGKILL at a random moment (every
// other life: the moment a save's temp file appears). After each
// kill the file on disk must be complete (valid JSON, checksum, shape) and the next start must
// load exactly it. Then a half-written file put there by hand: reported corrupt, set aside, the
// daemon runs and writes a good one.
TEST_F(DaemonPersistence, SigkillWhileSavingAtAHighRateAlwaysRestoresTheLastCompleteTheta) {
  std::mt19937 rng(20261217);
  std::uniform_int_distribution<int> delay_us(0, 40'000);  // about 0..4 saves
  double expect_norm = -1;  // the norm of the file on disk, -1 = no file yet
  int tmp_left = 0, loaded = 0;
  std::vector<double> norms;
  for (int life = 0; life < 50; ++life) {
    SCOPED_TRACE("life " + std::to_string(life));
    start_daemon(0.01);
    const json s = wait_status(
        [](const json& j) {
          return j.value("state", "") == "RUNNING" && j["persistence"]["saves"].get<int>() >= 2;
        },
        60000);
    ASSERT_TRUE(s.is_object() && s["persistence"]["saves"].get<int>() >= 2)
        << s.dump() << log_text();
    const json& restore = s["persistence"]["restore"];
    if (expect_norm < 0) {
      EXPECT_EQ(restore["status"], "missing") << restore.dump();
    } else {
      ASSERT_EQ(restore["status"], "loaded") << restore.dump() << log_text();
      EXPECT_NEAR(restore["theta_f_norm"].get<double>(), expect_norm, 1e-12 * expect_norm)
          << "a start did not load the file that was on disk";
      ++loaded;
    }
    EXPECT_EQ(s["persistence"]["last_error"], "") << s["persistence"].dump();
    if (life % 2 == 0) {
      std::this_thread::sleep_for(std::chrono::microseconds(delay_us(rng)));
    } else {
      // Aim inside a save: spin until the temp file exists (a save is between open and
      // rename), then kill. A random delay alone rarely lands in a window of microseconds.
      const auto until = Clock::now() + std::chrono::milliseconds(200);
      while (Clock::now() < until && !fs::exists(state + "/theta.json.tmp")) {
      }
    }
    daemon->signal(SIGKILL);
    const auto rc = daemon->wait_for(10000);
    ASSERT_TRUE(rc.has_value());
    ASSERT_EQ(*rc, 128 + SIGKILL) << "rigdrived ended by itself" << log_text();
    if (fs::exists(state + "/theta.json.tmp")) ++tmp_left;
    const OnDisk d = read_theta(state);
    ASSERT_TRUE(d.present) << "no theta.json after two saves";
    ASSERT_TRUE(d.complete) << d.problem;
    expect_norm = d.theta_f_norm;
    norms.push_back(d.theta_f_norm);
    for (const auto& e : fs::directory_iterator(state))
      ASSERT_EQ(e.path().filename().string().find(".bad-"), std::string::npos)
          << "a file was set aside: " << e.path();
  }
  // Θ changed between lives (the test could tell one generation from another), and some kills
  // landed inside a save (a temp file was left).
  const auto [lo, hi] = std::minmax_element(norms.begin(), norms.end());
  EXPECT_GT(*hi - *lo, 0.0) << "Θ never changed: the test cannot tell saves apart";
  EXPECT_GT(tmp_left, 0) << "no kill hit a save in progress";

  // A half-written theta.json (what a non-atomic writer would leave): reported, set aside.
  const std::string good = slurp(state + "/theta.json");
  std::ofstream(state + "/theta.json", std::ios::trunc) << good.substr(0, good.size() / 2);
  start_daemon(0.01);
  const json s = wait_status(
      [](const json& j) {
        return j.value("state", "") == "RUNNING" && j["persistence"]["saves"].get<int>() >= 1;
      },
      60000);
  ASSERT_TRUE(s.is_object()) << log_text();
  const json& restore = s["persistence"]["restore"];
  EXPECT_EQ(restore["status"], "corrupt") << restore.dump();
  const std::string aside = restore["set_aside"].get<std::string>();
  EXPECT_TRUE(!aside.empty() && fs::exists(aside)) << restore.dump();
  EXPECT_NE(log_text().find("saved Θ not used"), std::string::npos) << log_text();
  const auto rc = daemon->stop(30000);
  ASSERT_TRUE(rc.has_value());
  EXPECT_EQ(*rc, 0) << log_text();
  EXPECT_TRUE(read_theta(state).complete) << "the daemon did not write a good file after";
  std::printf(
      "[ figures  ] 50 SIGKILLs of rigdrived saving every 10 ms: %d restarts loaded the "
      "file on disk exactly (%d kills left a temp file: inside a save), never a corrupt "
      "file; ||Theta_f|| %.9g .. %.9g; a half-written file: corrupt, set aside\n",
      loaded, tmp_left, *lo, *hi);
}

// The state directory's filesystem fills up while rigdrived runs: each save fails with a clear
// error (status persistence.last_error, counted in persistence.failures, logged once, not at
// every attempt), the loop runs on, the file on disk stays the last complete Θ; space again:
// saving works, logged once.
TEST_F(DaemonPersistence, FullStateDirectoryIsAClearErrorAndTheLoopRunsOn) {
  ASSERT_TRUE(private_tmpfs(state, "64k"));
  start_daemon(0.02);
  json s =
      wait_status([](const json& j) { return j["persistence"]["saves"].get<int>() >= 1; }, 60000);
  ASSERT_TRUE(s.is_object()) << log_text();
  const double before_norm = read_theta(state).theta_f_norm;
  {
    const int fd = ::open((state + "/filler").c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
    ASSERT_GE(fd, 0);
    const std::string block(4096, 'x');
    while (::write(fd, block.data(), block.size()) > 0) {
    }
    ::close(fd);
  }
  const json full0 = wait_status(
      [](const json& j) { return j["persistence"]["failures"].get<int>() >= 1; }, 30000);
  ASSERT_TRUE(full0.is_object()) << log_text();
  s = wait_status(
      [&](const json& j) {
        return j["persistence"]["failures"].get<int>() >=
               full0["persistence"]["failures"].get<int>() + 20;
      },
      60000);
  ASSERT_TRUE(s.is_object()) << log_text();
  const std::string err = s["persistence"]["last_error"];
  EXPECT_NE(err.find("No space left on device"), std::string::npos) << err;
  EXPECT_NE(err.find(state + "/theta.json.tmp"), std::string::npos) << "names the file: " << err;
  // The loop: RUNNING, no fault, cycles advancing at the period while the saves failed.
  EXPECT_EQ(s["state"], "RUNNING") << s.dump();
  const uint64_t cycles = s["cycle"].get<uint64_t>() - full0["cycle"].get<uint64_t>();
  EXPECT_GT(cycles, 200u) << "the loop did not run on (20 failed saves at 20 ms)";
  const OnDisk d = read_theta(state);
  EXPECT_TRUE(d.complete) << d.problem;
  EXPECT_NE(d.theta_f_norm, 0.0);
  EXPECT_FALSE(fs::exists(state + "/theta.json.tmp"));
  const std::string logged = log_text();
  EXPECT_EQ(count_lines_with(logged, "No space left on device"), 1)
      << "a failing save at every attempt must not flood the log\n"
      << logged;
  const int failures = s["persistence"]["failures"].get<int>();
  // Space again.
  fs::remove(state + "/filler");
  s = wait_status([](const json& j) { return j["persistence"]["last_error"] == ""; }, 30000);
  EXPECT_EQ(s["persistence"]["last_error"], "") << s.dump();
  EXPECT_NE(log_text().find("saving Θ works again"), std::string::npos) << log_text();
  const auto rc = daemon->stop(30000);
  ASSERT_TRUE(rc.has_value());
  EXPECT_EQ(*rc, 0) << log_text();
  std::printf(
      "[ figures  ] full state dir: %d failed saves ('%s'), logged once; %llu cycles "
      "meanwhile, RUNNING; the file on disk stayed complete (||Theta_f|| %.9g, was "
      "%.9g); space again: saves resume, exit 0\n",
      failures, err.c_str(), static_cast<unsigned long long>(cycles), d.theta_f_norm, before_norm);
}

// The same with the filesystem remounted read-only; at SIGTERM it is still read-only, so the
// final save fails too: logged, exit 1 (docs/daemon.md exit codes).
TEST_F(DaemonPersistence, ReadOnlyStateDirectoryIsAClearErrorAndTheLoopRunsOn) {
  ASSERT_TRUE(private_tmpfs(state, "1m"));
  start_daemon(0.02);
  json s =
      wait_status([](const json& j) { return j["persistence"]["saves"].get<int>() >= 1; }, 60000);
  ASSERT_TRUE(s.is_object()) << log_text();
  ASSERT_EQ(::mount(nullptr, state.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, nullptr), 0)
      << std::strerror(errno);
  const json ro0 = wait_status(
      [](const json& j) { return j["persistence"]["failures"].get<int>() >= 1; }, 30000);
  ASSERT_TRUE(ro0.is_object()) << log_text();
  s = wait_status(
      [&](const json& j) {
        return j["persistence"]["failures"].get<int>() >=
               ro0["persistence"]["failures"].get<int>() + 20;
      },
      60000);
  ASSERT_TRUE(s.is_object()) << log_text();
  const std::string err = s["persistence"]["last_error"];
  EXPECT_NE(err.find("Read-only file system"), std::string::npos) << err;
  EXPECT_EQ(s["state"], "RUNNING") << s.dump();
  const uint64_t cycles = s["cycle"].get<uint64_t>() - ro0["cycle"].get<uint64_t>();
  EXPECT_GT(cycles, 200u);
  EXPECT_TRUE(read_theta(state).complete);
  EXPECT_EQ(count_lines_with(log_text(), "Read-only file system"), 1) << log_text();
  const auto rc = daemon->stop(30000);
  ASSERT_TRUE(rc.has_value());
  EXPECT_EQ(*rc, 1) << "Θ could not be saved at shutdown: exit 1\n" << log_text();
  EXPECT_NE(log_text().find("saving Θ at shutdown"), std::string::npos) << log_text();
  std::printf(
      "[ figures  ] read-only state dir: %d failed saves ('%s'), logged once; %llu "
      "cycles meanwhile, RUNNING; SIGTERM: final save fails, exit 1\n",
      s["persistence"]["failures"].get<int>(), err.c_str(),
      static_cast<unsigned long long>(cycles));
  ASSERT_EQ(::mount(nullptr, state.c_str(), nullptr, MS_REMOUNT, nullptr), 0);
}
