#include "rigdrive/daemon/persistence.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace rigdrive::daemon {
namespace {

std::string errtext(const std::string& what, const std::string& path) {
  return what + " '" + path + "': " + std::strerror(errno);
}

uint64_t checksum(const ThetaRecord& r) {
  uint64_t h = fnv1a64(r.theta_f.data(), r.theta_f.size() * sizeof(double));
  return fnv1a64(r.theta_g.data(), r.theta_g.size() * sizeof(double), h);
}

std::string hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Writes all of buf to fd, retrying short writes and EINTR.
bool write_all(int fd, const std::string& buf) {
  std::size_t off = 0;
  while (off < buf.size()) {
    const ssize_t n = ::write(fd, buf.data() + off, buf.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    off += static_cast<std::size_t>(n);
  }
  return true;
}

std::string set_aside(const std::string& path) {
  const std::string to =
      path + ".bad-" + std::to_string(static_cast<long long>(std::time(nullptr)));
  if (std::rename(path.c_str(), to.c_str()) != 0) return "";
  return to;
}

}  // namespace

uint64_t fnv1a64(const void* data, std::size_t n, uint64_t h) noexcept {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

std::optional<std::string> save_theta(const std::string& dir, const ThetaRecord& rec) {
  nlohmann::json j{
      {"format", "rigdrive-theta"},      {"version", kThetaFormatVersion},
      {"controller", rec.controller},    {"rules", rec.rules},
      {"outputs", rec.outputs},          {"saved_unix_s", static_cast<int64_t>(std::time(nullptr))},
      {"theta_f", rec.theta_f},          {"theta_g", rec.theta_g},
      {"checksum", hex64(checksum(rec))}};
  const std::string text = j.dump() + "\n";
  const std::string path = dir + "/" + kThetaFileName;
  const std::string tmp = path + ".tmp";

  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
  if (fd < 0) return errtext("cannot create", tmp);
  if (!write_all(fd, text)) {
    std::string e = errtext("cannot write", tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return e;
  }
  if (::fsync(fd) != 0) {
    std::string e = errtext("fsync failed on", tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return e;
  }
  if (::close(fd) != 0) {
    std::string e = errtext("close failed on", tmp);
    ::unlink(tmp.c_str());
    return e;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::string e = errtext("cannot rename onto", path);
    ::unlink(tmp.c_str());
    return e;
  }
  // The rename is durable only once the directory entry is on disk.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) return errtext("cannot open directory", dir);
  const int rc = ::fsync(dfd);
  const int fsync_errno = errno;
  ::close(dfd);
  if (rc != 0) {
    errno = fsync_errno;
    return errtext("fsync failed on directory", dir);
  }
  return std::nullopt;
}

LoadResult load_theta(const std::string& dir, const std::string& controller, int rules,
                      int outputs) {
  LoadResult r;
  const std::string path = dir + "/" + kThetaFileName;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (errno == ENOENT) return r;  // missing: first start
    r.status = LoadStatus::corrupt;
    r.message = errtext("cannot read", path);
    return r;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  in.close();

  auto bad = [&](LoadStatus st, std::string msg) {
    r.status = st;
    r.message = path + ": " + std::move(msg);
    r.set_aside = set_aside(path);
    r.record = {};
    return r;
  };

  const nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object())
    return bad(LoadStatus::corrupt, "not valid JSON (truncated?)");
  try {
    if (j.value("format", "") != "rigdrive-theta")
      return bad(LoadStatus::corrupt, "not a theta file");
    const int version = j.at("version").get<int>();
    if (version != kThetaFormatVersion)
      return bad(LoadStatus::incompatible, "format version " + std::to_string(version) +
                                               ", expected " + std::to_string(kThetaFormatVersion));
    r.record.controller = j.at("controller").get<std::string>();
    r.record.rules = j.at("rules").get<int>();
    r.record.outputs = j.at("outputs").get<int>();
    r.record.theta_f = j.at("theta_f").get<std::vector<double>>();
    r.record.theta_g = j.at("theta_g").get<std::vector<double>>();
    const std::string sum = j.at("checksum").get<std::string>();
    const auto n =
        static_cast<std::size_t>(r.record.rules) * static_cast<std::size_t>(r.record.outputs);
    if (r.record.theta_f.size() != n || r.record.theta_g.size() != n)
      return bad(LoadStatus::corrupt, "vector lengths do not match rules x outputs");
    if (sum != hex64(checksum(r.record))) return bad(LoadStatus::corrupt, "checksum mismatch");
    for (double v : r.record.theta_f)
      if (!std::isfinite(v)) return bad(LoadStatus::corrupt, "non-finite value in theta_f");
    for (double v : r.record.theta_g)
      if (!std::isfinite(v)) return bad(LoadStatus::corrupt, "non-finite value in theta_g");
  } catch (const nlohmann::json::exception& e) {
    return bad(LoadStatus::corrupt, std::string("missing or mistyped field: ") + e.what());
  }
  if (r.record.controller != controller || r.record.rules != rules || r.record.outputs != outputs) {
    return bad(LoadStatus::incompatible, "saved for controller '" + r.record.controller + "' " +
                                             std::to_string(r.record.rules) + "x" +
                                             std::to_string(r.record.outputs) + ", running '" +
                                             controller + "' " + std::to_string(rules) + "x" +
                                             std::to_string(outputs));
  }
  r.status = LoadStatus::loaded;
  return r;
}

}  // namespace rigdrive::daemon
