// Θ persistence under injected faults (docs/reliability.md): the process saving Θ is
// SIGKILLed at random moments while saving at full rate, and the state directory's filesystem
// is full or read-only (a small tmpfs in a private mount namespace). Each time the file on disk
// is either the last complete Θ or absent; never a half-written file, never a crash.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>

#include "rigdrive/daemon/persistence.hpp"

namespace rd = rigdrive::daemon;
namespace fs = std::filesystem;

namespace {

// Generation g: every Θ_f value is g, every Θ_g value -g (so a mixed file cannot pass).
rd::ThetaRecord generation(int64_t g) {
  rd::ThetaRecord r{"afhinf", 100, 4, {}, {}};
  r.theta_f.assign(400, static_cast<double>(g));
  r.theta_g.assign(400, -static_cast<double>(g));
  return r;
}

// The generation stored in dir, 0 if there is no file; fails the test on anything but a
// complete, consistent file.
int64_t stored_generation(const std::string& dir) {
  const rd::LoadResult r = rd::load_theta(dir, "afhinf", 100, 4);
  if (r.status == rd::LoadStatus::missing) return 0;
  EXPECT_EQ(r.status, rd::LoadStatus::loaded) << r.message;
  if (r.status != rd::LoadStatus::loaded) return -1;
  const double g = r.record.theta_f.front();
  for (double v : r.record.theta_f) EXPECT_EQ(v, g);
  for (double v : r.record.theta_g) EXPECT_EQ(v, -g);
  return static_cast<int64_t>(g);
}

std::string make_temp_dir(const char* name) {
  std::string tmpl = ::testing::TempDir() + "/" + name + "-XXXXXX";
  if (::mkdtemp(tmpl.data()) == nullptr) return {};
  return tmpl;
}

}  // namespace

TEST(PersistenceFaults, SigkillWhileSavingAtFullRateNeverLeavesAHalfFile) {
  const std::string dir = make_temp_dir("rigdrive-kill");
  ASSERT_FALSE(dir.empty());
  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> fraction(0.0, 2.0);
  int64_t last = 0;
  int during_write = 0;  // kills that left a temp file behind: the kill hit a save in progress
  for (int kill_no = 0; kill_no < 50; ++kill_no) {
    int progress[2];
    ASSERT_EQ(::pipe(progress), 0);
    const auto started = std::chrono::steady_clock::now();
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      // Saver: continues from what is on disk, as a restarted rigdrived would, and reports
      // each completed save with one byte on the pipe.
      ::close(progress[0]);
      const rd::LoadResult r = rd::load_theta(dir, "afhinf", 100, 4);
      int64_t g =
          r.status == rd::LoadStatus::loaded ? static_cast<int64_t>(r.record.theta_f[0]) : 0;
      for (;;) {
        if (rd::save_theta(dir, generation(++g))) ::_exit(3);
        const char done = 1;
        (void)!::write(progress[1], &done, 1);
      }
    }
    ::close(progress[1]);
    // Kill at a random moment within about two saves after the first completed one (timing
    // from this very life, so the test holds on a loaded machine too).
    pollfd pfd{progress[0], POLLIN, 0};
    ASSERT_EQ(::poll(&pfd, 1, 20'000), 1) << "kill " << kill_no << ": no save completed in 20 s";
    const auto one_save = std::chrono::steady_clock::now() - started;
    std::this_thread::sleep_for(std::chrono::duration_cast<std::chrono::microseconds>(
        one_save * fraction(rng)));
    ASSERT_EQ(::kill(pid, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ::close(progress[0]);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
        << "the saver stopped by itself (status " << status << "): a save failed";
    if (fs::exists(dir + "/theta.json.tmp")) ++during_write;
    const int64_t g = stored_generation(dir);
    ASSERT_GT(g, last) << "kill " << kill_no << ": not the last complete Θ (-1: corrupt)";
    last = g;
    for (const auto& e : fs::directory_iterator(dir))
      ASSERT_EQ(e.path().filename().string().find(".bad-"), std::string::npos)
          << "a file was set aside after kill " << kill_no;
  }
  // The test is only meaningful if some kills landed inside a save.
  EXPECT_GT(during_write, 0) << "no kill hit a save in progress";
  std::printf("[ info ] 50 kills, %d during a write, last generation %lld\n", during_write,
              static_cast<long long>(last));
  fs::remove_all(dir);
}

namespace {
// Runs fn in a child with a private mount namespace and a tmpfs of `size` mounted on dir.
// Exit status: 0 ok, 1 a check failed (message on stderr), 3 the tmpfs could not be set up.
int in_tmpfs(const std::string& dir, const char* size, void (*fn)(const std::string&)) {
  const pid_t pid = ::fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    const int flags = ::geteuid() == 0 ? CLONE_NEWNS : (CLONE_NEWUSER | CLONE_NEWNS);
    if (::unshare(flags) != 0 ||
        ::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0 ||
        ::mount("tmpfs", dir.c_str(), "tmpfs", 0, (std::string("size=") + size).c_str()) != 0) {
      std::perror("in_tmpfs: cannot mount a tmpfs (needs root or user namespaces)");
      ::_exit(3);
    }
    fn(dir);
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

#define CHILD_CHECK(cond, msg)                                                 \
  do {                                                                         \
    if (!(cond)) {                                                             \
      std::fprintf(stderr, "%s:%d: %s: %s\n", __FILE__, __LINE__, #cond, msg); \
      ::_exit(1);                                                              \
    }                                                                          \
  } while (0)

int64_t child_generation(const std::string& dir) {
  const rd::LoadResult r = rd::load_theta(dir, "afhinf", 100, 4);
  if (r.status != rd::LoadStatus::loaded) return r.status == rd::LoadStatus::missing ? 0 : -1;
  return static_cast<int64_t>(r.record.theta_f[0]);
}

void full_filesystem(const std::string& dir) {
  CHILD_CHECK(!rd::save_theta(dir, generation(1)), "first save on an empty tmpfs");
  // Fill the rest of the filesystem.
  {
    const int fd = ::open((dir + "/filler").c_str(), O_WRONLY | O_CREAT, 0600);
    CHILD_CHECK(fd >= 0, "filler");
    const std::string block(4096, 'x');
    while (::write(fd, block.data(), block.size()) > 0) {
    }
    ::close(fd);
  }
  const auto err = rd::save_theta(dir, generation(2));
  CHILD_CHECK(err.has_value(), "a save on a full filesystem reported success");
  CHILD_CHECK(err->find("No space left on device") != std::string::npos, err->c_str());
  CHILD_CHECK(err->find(dir) != std::string::npos, "the error does not name the file");
  CHILD_CHECK(!fs::exists(dir + "/theta.json.tmp"), "the temp file was left behind");
  CHILD_CHECK(child_generation(dir) == 1, "the last complete Θ is not what loads");
  // Space again: the next save works.
  fs::remove(dir + "/filler");
  CHILD_CHECK(!rd::save_theta(dir, generation(3)), "save after space was freed");
  CHILD_CHECK(child_generation(dir) == 3, "generation 3");
}

void read_only_filesystem(const std::string& dir) {
  CHILD_CHECK(!rd::save_theta(dir, generation(7)), "save before remount");
  CHILD_CHECK(::mount(nullptr, dir.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, nullptr) == 0,
              "remount read-only");
  const auto err = rd::save_theta(dir, generation(8));
  CHILD_CHECK(err.has_value(), "a save on a read-only filesystem reported success");
  CHILD_CHECK(err->find("Read-only file system") != std::string::npos, err->c_str());
  CHILD_CHECK(child_generation(dir) == 7, "the saved Θ still loads");
}
}  // namespace

TEST(PersistenceFaults, FullFilesystemKeepsTheLastCompleteTheta) {
  const std::string dir = make_temp_dir("rigdrive-full");
  ASSERT_FALSE(dir.empty());
  EXPECT_EQ(in_tmpfs(dir, "64k", &full_filesystem), 0);
  fs::remove_all(dir);
}

TEST(PersistenceFaults, ReadOnlyFilesystemIsAClearError) {
  const std::string dir = make_temp_dir("rigdrive-ro");
  ASSERT_FALSE(dir.empty());
  EXPECT_EQ(in_tmpfs(dir, "64k", &read_only_filesystem), 0);
  fs::remove_all(dir);
}
