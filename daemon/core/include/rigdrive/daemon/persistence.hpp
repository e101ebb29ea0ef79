// Persistence of what the controller learned (Θ_f, Θ_g).
//
// File: <state_dir>/theta.json, a JSON object
//   {"format":"rigdrive-theta","version":1,"controller":"afhinf","rules":100,"outputs":4,
//    "saved_unix_s":..., "theta_f":[...400], "theta_g":[...400], "checksum":"<fnv1a-64 hex>"}
// Doubles are written with 17 significant digits (exact round trip). The checksum covers the
// raw bytes of both vectors, so a file that still parses but was damaged is caught too.
// Writing is atomic: temp file in the same directory, fsync, rename over the old file, fsync
// the directory. Not RT-safe (non-RT thread only).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rigdrive::daemon {

inline constexpr int kThetaFormatVersion = 1;
inline constexpr const char* kThetaFileName = "theta.json";

struct ThetaRecord {
  std::string controller;  // controller name (a file from another controller is incompatible)
  int rules = 0;
  int outputs = 0;
  std::vector<double> theta_f;
  std::vector<double> theta_g;
};

// The file's text for a record (what save_theta writes; parse_theta reads it back bit-exact).
std::string theta_text(const ThetaRecord& rec);
// Returns an error text (naming the path and the failing call with errno text) or nullopt.
std::optional<std::string> save_theta(const std::string& state_dir, const ThetaRecord& rec);

enum class LoadStatus : uint8_t {
  loaded,        // record filled, compatible
  missing,       // no file: first start
  incompatible,  // other version, controller or shape: set aside
  corrupt,       // unreadable, truncated, bad JSON, bad checksum, non-finite: set aside
};

struct LoadResult {
  LoadStatus status = LoadStatus::missing;
  ThetaRecord record;
  std::string message;    // what was wrong (empty when loaded/missing)
  std::string set_aside;  // where a bad file was moved ("" if none)
};

// Loads and checks against what the running controller expects. A bad file is renamed to
// theta.json.bad-<unix time> (kept for inspection) so that the next save does not fail on it and
// the next start does not report it again.
LoadResult load_theta(const std::string& state_dir, const std::string& controller, int rules,
                      int outputs);

// The checks of load_theta on a file's text, without touching the disk (no set-aside; message
// without the path). Never throws (except std::bad_alloc).
LoadResult parse_theta(std::string_view text, const std::string& controller, int rules,
                       int outputs);
// A theta file larger than this is corrupt (a 100x4 file is ~15 KB).
inline constexpr std::size_t kMaxThetaFileBytes = 16 << 20;

uint64_t fnv1a64(const void* data, std::size_t n, uint64_t h = 1469598103934665603ull) noexcept;

}  // namespace rigdrive::daemon
