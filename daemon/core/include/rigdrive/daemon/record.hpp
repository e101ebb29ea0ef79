// rigdrived --record FILE: one CSV row per control cycle of a run (HIL or embedded), with the
// columns of `rigdrive-sim offline --csv` that the daemon knows (t, the estimated state, the
// torque sent) plus the daemon's state. The RT thread only pushes a fixed-size sample into a
// ring (wait-free, no allocation); the non-RT thread formats and writes the rows.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "rigdrive/daemon/safety.hpp"
#include "rigdrive/daemon/spsc_ring.hpp"

namespace rigdrive::daemon {

struct RecordSample {
  int64_t t_ns = 0;           // cycle deadline, from the loop's first cycle
  std::array<double, 8> x{};  // the estimate: rho, theta, phi, alpha and their rates
  double torque_nm = 0.0;     // what went out in the drive RPDO
  State state = State::init;
};

// 2048 cycles: 2 s at 1 kHz between two drains of the non-RT thread (it drains every ~10 ms).
using RecordRing = SpscRing<RecordSample, 2048>;

// "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,state" (offline's first ten).
[[nodiscard]] std::string_view record_csv_header() noexcept;

// One row, '\n' included, into buf (no allocation). Returns the length, 0 if buf is too small.
[[nodiscard]] std::size_t format_record_row(const RecordSample& s, char* buf,
                                            std::size_t size) noexcept;
inline constexpr std::size_t kRecordRowMax = 11 * 32;

// Non-RT side: drains the ring into the file. Write errors are counted, not thrown; the first
// one is kept as text for the log and the exit code.
class RecordWriter {
 public:
  RecordWriter() = default;
  RecordWriter(const RecordWriter&) = delete;
  RecordWriter& operator=(const RecordWriter&) = delete;
  ~RecordWriter();

  // Creates (truncates) the file and writes the header. False with error() on failure.
  bool open(const std::string& path);
  // Writes every sample in the ring. Returns the rows written.
  std::size_t drain(RecordRing& ring);
  // Flushes and closes. False if any write (or the close) failed.
  bool close();

  [[nodiscard]] uint64_t rows() const noexcept { return rows_; }
  [[nodiscard]] const std::string& error() const noexcept { return error_; }
  [[nodiscard]] bool failed() const noexcept { return !error_.empty(); }

 private:
  void fail(const char* what);
  std::FILE* file_ = nullptr;
  std::string path_;
  uint64_t rows_ = 0;
  std::string error_;
};

}  // namespace rigdrive::daemon
