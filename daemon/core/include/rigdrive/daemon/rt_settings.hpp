// Real-time settings of the loop thread. Each one that was requested and could not be applied
// is reported (errno kept), never silently ignored: the log and status show it.
#pragma once

#include <cstddef>
#include <string>

namespace rigdrive::daemon {

// The `rt` section of the configuration.
struct RtConfig {
  int fifo_priority = 80;   // SCHED_FIFO priority 1..99; 0 = stay SCHED_OTHER (not requested)
  int cpu = -1;             // pin the RT thread to this CPU; -1 = no affinity
  bool lock_memory = true;  // mlockall(MCL_CURRENT | MCL_FUTURE)
};

struct RtSettingResult {
  bool requested = false;
  bool applied = false;
  int error = 0;  // errno when requested and not applied
};

struct RtReport {
  RtSettingResult fifo;      // SCHED_FIFO at cfg.fifo_priority
  RtSettingResult affinity;  // pin to cfg.cpu
  RtSettingResult mlock;     // mlockall(MCL_CURRENT|MCL_FUTURE)
  RtSettingResult prefault;  // stack pre-fault (always requested with mlock)
  [[nodiscard]] bool all_applied() const noexcept;
};

// Stack of every thread rigdrived starts (RT loop, embedded simulator). glibc's default is
// RLIMIT_STACK (8 MiB): under mlockall each thread's whole stack is resident, which made most of
// rigdrived's RSS. The RT cycles use ~12 KiB (painted: RtLoop.StackHighWater* test; the same
// run unlocked shows 12 KiB resident of each thread's stack); 256 KiB leaves 4x the room for that
// plus the pre-fault (no recursion, no large locals on these threads).
inline constexpr std::size_t kThreadStackBytes = 256 * 1024;
// What the RT thread touches of its stack before the loop (with lock_memory): mlockall already
// makes a new thread's stack resident; this covers a kernel that did not (MCL_FUTURE failed).
inline constexpr std::size_t kPrefaultStackBytes = 32 * 1024;
// Sets the default stack size of threads created afterwards (pthread_setattr_default_np).
// Call first thing in main, before any thread exists. Returns the errno on failure, 0 when set.
int set_default_thread_stack(std::size_t bytes) noexcept;

// Process-wide part (mlockall): call before starting threads. Never throws.
void apply_memory_settings(const RtConfig& cfg, RtReport& report) noexcept;
// Calling-thread part (SCHED_FIFO, affinity): call first thing in the RT thread. Never throws,
// never allocates.
void apply_thread_settings(const RtConfig& cfg, RtReport& report) noexcept;

// One line per setting that was requested and failed (empty when all fine).
std::string describe_failures(const RtConfig& cfg, const RtReport& report);

}  // namespace rigdrive::daemon
