// Real-time settings of the loop thread. Each one that was requested and could not be applied
// is reported (errno kept), never silently ignored: the log and status show it.
#pragma once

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

// Process-wide part (mlockall): call before starting threads. Never throws.
void apply_memory_settings(const RtConfig& cfg, RtReport& report) noexcept;
// Calling-thread part (SCHED_FIFO, affinity): call first thing in the RT thread. Never throws,
// never allocates.
void apply_thread_settings(const RtConfig& cfg, RtReport& report) noexcept;

// One line per setting that was requested and failed (empty when all fine).
std::string describe_failures(const RtConfig& cfg, const RtReport& report);

}  // namespace rigdrive::daemon
