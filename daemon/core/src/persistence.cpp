#include "rigdrive/daemon/persistence.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <nlohmann/json.hpp>

#include "rigdrive/common/strict_json.hpp"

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

std::string theta_text(const ThetaRecord& rec) {
  nlohmann::json j{
      {"format", "rigdrive-theta"},      {"version", kThetaFormatVersion},
      {"controller", rec.controller},    {"rules", rec.rules},
      {"outputs", rec.outputs},          {"saved_unix_s", static_cast<int64_t>(std::time(nullptr))},
      {"theta_f", rec.theta_f},          {"theta_g", rec.theta_g},
      {"checksum", hex64(checksum(rec))}};
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

std::optional<std::string> save_theta(const std::string& dir, const ThetaRecord& rec) {
  const std::string text = theta_text(rec);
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

LoadResult parse_theta(std::string_view text, const std::string& controller, int rules,
                       int outputs) {
  LoadResult r;
  auto bad = [&](LoadStatus st, std::string msg) {
    r.status = st;
    r.message = std::move(msg);
    r.record = {};
    return r;
  };
  nlohmann::json j;
  if (auto err = common::parse_json_strict(text, j)) {
    if (err->message == "duplicate key") return bad(LoadStatus::corrupt, err->text());
    return bad(LoadStatus::corrupt, "not valid JSON (truncated?): " + err->text());
  }
  if (!j.is_object()) return bad(LoadStatus::corrupt, "not valid JSON (truncated?): not an object");
  // Strict typed reads: a missing or mistyped field names itself.
  std::string problem;
  auto field = [&](const char* key) -> const nlohmann::json* {
    const auto it = j.find(key);
    if (it == j.end()) {
      problem = std::string("missing field '") + key + "'";
      return nullptr;
    }
    return &*it;
  };
  auto integer = [&](const char* key, int64_t lo, int64_t hi, int& out) {
    const nlohmann::json* v = field(key);
    if (v == nullptr) return false;
    if (!v->is_number_integer() || (v->is_number_unsigned() && v->get<uint64_t>() > 1u << 30) ||
        v->get<int64_t>() < lo || v->get<int64_t>() > hi) {
      problem = std::string("field '") + key + "' must be an integer in " + std::to_string(lo) +
                ".." + std::to_string(hi);
      return false;
    }
    out = static_cast<int>(v->get<int64_t>());
    return true;
  };
  auto text_field = [&](const char* key, std::string& out) {
    const nlohmann::json* v = field(key);
    if (v == nullptr) return false;
    if (!v->is_string()) {
      problem = std::string("field '") + key + "' must be a string";
      return false;
    }
    out = v->get<std::string>();
    return true;
  };
  auto numbers = [&](const char* key, std::vector<double>& out) {
    const nlohmann::json* v = field(key);
    if (v == nullptr) return false;
    if (!v->is_array()) {
      problem = std::string("field '") + key + "' must be an array of numbers";
      return false;
    }
    out.clear();
    out.reserve(v->size());
    for (const auto& e : *v) {
      if (!e.is_number()) {
        problem = std::string("field '") + key + "' must be an array of numbers";
        return false;
      }
      out.push_back(e.get<double>());
    }
    return true;
  };
  std::string format;
  if (!text_field("format", format) || format != "rigdrive-theta")
    return bad(LoadStatus::corrupt, "not a theta file");
  int version = 0;
  if (!integer("version", 0, 1 << 30, version))
    return bad(LoadStatus::corrupt, "missing or mistyped field: " + problem);
  if (version != kThetaFormatVersion)
    return bad(LoadStatus::incompatible, "format version " + std::to_string(version) +
                                             ", expected " + std::to_string(kThetaFormatVersion));
  std::string sum;
  if (!text_field("controller", r.record.controller) ||
      !integer("rules", 0, 1 << 20, r.record.rules) ||
      !integer("outputs", 0, 1 << 20, r.record.outputs) || !numbers("theta_f", r.record.theta_f) ||
      !numbers("theta_g", r.record.theta_g) || !text_field("checksum", sum))
    return bad(LoadStatus::corrupt, "missing or mistyped field: " + problem);
  const auto n =
      static_cast<std::size_t>(r.record.rules) * static_cast<std::size_t>(r.record.outputs);
  if (r.record.theta_f.size() != n || r.record.theta_g.size() != n)
    return bad(LoadStatus::corrupt, "vector lengths do not match rules x outputs");
  if (sum != hex64(checksum(r.record))) return bad(LoadStatus::corrupt, "checksum mismatch");
  for (double v : r.record.theta_f)
    if (!std::isfinite(v)) return bad(LoadStatus::corrupt, "non-finite value in theta_f");
  for (double v : r.record.theta_g)
    if (!std::isfinite(v)) return bad(LoadStatus::corrupt, "non-finite value in theta_g");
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

LoadResult load_theta(const std::string& dir, const std::string& controller, int rules,
                      int outputs) {
  LoadResult r;
  const std::string path = dir + "/" + kThetaFileName;
  std::string text;
  int errnum = 0;
  if (auto err = common::read_text_file(path, kMaxThetaFileBytes, text, &errnum)) {
    if (errnum == ENOENT) return r;  // missing: first start
    r.status = LoadStatus::corrupt;
    r.message = *err;
    // An oversized file is set aside like any bad one; an unreadable one cannot be moved safely.
    if (err->find("larger than") != std::string::npos) r.set_aside = set_aside(path);
    return r;
  }
  r = parse_theta(text, controller, rules, outputs);
  if (r.status == LoadStatus::corrupt || r.status == LoadStatus::incompatible) {
    r.message = path + ": " + r.message;
    r.set_aside = set_aside(path);
  }
  return r;
}

}  // namespace rigdrive::daemon
