#include "rigdrive/daemon/rt_settings.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>

namespace rigdrive::daemon {

bool RtReport::all_applied() const noexcept {
  for (const auto* r : {&fifo, &affinity, &mlock, &prefault})
    if (r->requested && !r->applied) return false;
  return true;
}

namespace {
// Touch a stack region once so its pages are resident (and locked under mlockall) before the
// loop runs: a page fault in the loop is an unbounded delay.
__attribute__((noinline)) void prefault_stack() noexcept {
  unsigned char buf[kPrefaultStackBytes];
  std::memset(buf, 0, sizeof buf);
  asm volatile("" : : "r"(buf) : "memory");  // keep the writes: they are the point
}
}  // namespace

int set_default_thread_stack(std::size_t bytes) noexcept {
  pthread_attr_t attr;
  if (int rc = ::pthread_getattr_default_np(&attr); rc != 0) return rc;
  int rc = ::pthread_attr_setstacksize(&attr, bytes);
  if (rc == 0) rc = ::pthread_setattr_default_np(&attr);
  ::pthread_attr_destroy(&attr);
  return rc;
}

void apply_memory_settings(const RtConfig& cfg, RtReport& report) noexcept {
  report.mlock.requested = cfg.lock_memory;
  if (cfg.lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      report.mlock.applied = true;
    } else {
      report.mlock.error = errno;
    }
  }
}

void apply_thread_settings(const RtConfig& cfg, RtReport& report) noexcept {
  report.prefault.requested = cfg.lock_memory;
  if (cfg.lock_memory) {
    prefault_stack();
    report.prefault.applied = true;
  }
  report.affinity.requested = cfg.cpu >= 0;
  if (cfg.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(cfg.cpu), &set);
    const int rc = ::pthread_setaffinity_np(::pthread_self(), sizeof set, &set);
    report.affinity.applied = rc == 0;
    report.affinity.error = rc;
  }
  report.fifo.requested = cfg.fifo_priority > 0;
  if (cfg.fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = cfg.fifo_priority;
    const int rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp);
    report.fifo.applied = rc == 0;
    report.fifo.error = rc;
  }
}

std::string describe_failures(const RtConfig& cfg, const RtReport& r) {
  std::string out;
  auto add = [&](const RtSettingResult& s, const std::string& what, const char* hint) {
    if (!s.requested || s.applied) return;
    if (!out.empty()) out += "; ";
    out += what + " not applied: " + std::strerror(s.error) + hint;
  };
  add(r.fifo, "SCHED_FIFO priority " + std::to_string(cfg.fifo_priority),
      " (needs CAP_SYS_NICE or an RLIMIT_RTPRIO; set rt.fifo_priority 0 to run without)");
  add(r.affinity, "CPU affinity to cpu " + std::to_string(cfg.cpu), "");
  add(r.mlock, "mlockall", " (needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK)");
  return out;
}

}  // namespace rigdrive::daemon
