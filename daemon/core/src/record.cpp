#include "rigdrive/daemon/record.hpp"

#include <cerrno>
#include <charconv>
#include <cstring>

namespace rigdrive::daemon {

std::string_view record_csv_header() noexcept {
  return "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,state\n";
}

std::size_t format_record_row(const RecordSample& s, char* buf, std::size_t size) noexcept {
  char* p = buf;
  char* const end = buf + size;
  // Shortest round-trip text (std::to_chars): exact, as offline's CSV.
  const auto put = [&](double v) {
    if (p == end) return false;
    const auto r = std::to_chars(p, end, v);
    if (r.ec != std::errc{}) return false;
    p = r.ptr;
    return true;
  };
  const auto sep = [&] {
    if (p == end) return false;
    *p++ = ',';
    return true;
  };
  // Division, not * 1e-9: the nearest double to the exact time (0.011, not 0.011000000000000001).
  if (!put(static_cast<double>(s.t_ns) / 1e9)) return 0;
  for (double v : s.x)
    if (!sep() || !put(v)) return 0;
  if (!sep() || !put(s.torque_nm) || !sep()) return 0;
  const std::string_view name = state_name(s.state);
  if (static_cast<std::size_t>(end - p) < name.size() + 1) return 0;
  std::memcpy(p, name.data(), name.size());
  p += name.size();
  *p++ = '\n';
  return static_cast<std::size_t>(p - buf);
}

RecordWriter::~RecordWriter() {
  (void)close();
}

void RecordWriter::fail(const char* what) {
  if (error_.empty()) error_ = std::string(what) + " '" + path_ + "': " + std::strerror(errno);
}

bool RecordWriter::open(const std::string& path) {
  path_ = path;
  file_ = std::fopen(path.c_str(), "w");
  if (file_ == nullptr) {
    fail("cannot create");
    return false;
  }
  const std::string_view h = record_csv_header();
  if (std::fwrite(h.data(), 1, h.size(), file_) != h.size()) fail("cannot write");
  return !failed();
}

std::size_t RecordWriter::drain(RecordRing& ring) {
  std::size_t n = 0;
  std::array<char, kRecordRowMax> buf{};
  while (auto s = ring.try_pop()) {
    if (file_ == nullptr || failed()) continue;  // keep the ring empty; the error is reported
    const std::size_t len = format_record_row(*s, buf.data(), buf.size());
    if (len == 0 || std::fwrite(buf.data(), 1, len, file_) != len) {
      if (len == 0) errno = EOVERFLOW;
      fail("cannot write");
      continue;
    }
    ++rows_;
    ++n;
  }
  return n;
}

bool RecordWriter::close() {
  if (file_ == nullptr) return !failed();
  if (std::fflush(file_) != 0) fail("cannot write");
  if (std::fclose(file_) != 0) fail("cannot close");
  file_ = nullptr;
  return !failed();
}

}  // namespace rigdrive::daemon
