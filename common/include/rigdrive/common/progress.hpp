// A progress bar for long runs, drawn on stderr only when it is a terminal (never in CI logs or
// redirected output). The text is a pure function; the bar redraws at most every 0.2 s.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

namespace rigdrive::common {

// "label [#########-----------]  45%  12.3 s, ~15.0 s left" (width = the bar's cells).
inline std::string progress_text(const std::string& label, double fraction, double elapsed_s,
                                 int width = 30) {
  if (!std::isfinite(fraction)) fraction = 0.0;
  fraction = std::clamp(fraction, 0.0, 1.0);
  width = std::max(width, 1);
  const int filled = static_cast<int>(std::floor(fraction * width + 1e-9));
  std::string s = label + " [" + std::string(static_cast<std::size_t>(filled), '#') +
                  std::string(static_cast<std::size_t>(width - filled), '-') + "] ";
  char tail[80];
  if (fraction > 0.0 && fraction < 1.0) {
    std::snprintf(tail, sizeof tail, "%3d%%  %.1f s, ~%.1f s left",
                  static_cast<int>(fraction * 100.0), elapsed_s,
                  elapsed_s * (1.0 - fraction) / fraction);
  } else {
    std::snprintf(tail, sizeof tail, "%3d%%  %.1f s", static_cast<int>(fraction * 100.0),
                  elapsed_s);
  }
  return s + tail;
}

class ProgressBar {
 public:
  // enabled: draw at all (default: stderr is a terminal).
  explicit ProgressBar(std::string label, bool enabled = ::isatty(STDERR_FILENO) == 1)
      : label_(std::move(label)), enabled_(enabled), t0_(Clock::now()), last_(t0_) {}
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  ~ProgressBar() { finish(); }

  void update(double fraction) {
    if (!enabled_) return;
    const auto now = Clock::now();
    if (now - last_ < std::chrono::milliseconds(200)) return;
    last_ = now;
    draw(fraction, now);
    drawn_ = true;
  }
  // Erases the bar (the run's own output follows on a clean line).
  void finish() {
    if (!enabled_ || !drawn_) return;
    std::fputs("\r\033[K", stderr);
    std::fflush(stderr);
    drawn_ = false;
  }

 private:
  using Clock = std::chrono::steady_clock;
  void draw(double fraction, Clock::time_point now) const {
    const double elapsed = std::chrono::duration<double>(now - t0_).count();
    std::fprintf(stderr, "\r%s\033[K", progress_text(label_, fraction, elapsed).c_str());
    std::fflush(stderr);
  }
  std::string label_;
  bool enabled_;
  bool drawn_ = false;
  Clock::time_point t0_, last_;
};

}  // namespace rigdrive::common
