// Reading and writing a rig file (config/rigs/NAME.json, docs/rigs.md): strict JSON, every model
// key by its parameter name, unknown keys refused, every error naming the file, the key and the
// value. Apart from rig.hpp so that the real-time headers stay free of JSON.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "rigdrive/common/rig.hpp"

namespace rigdrive::rig {

// The keys a rig file accepts besides the model's parameter names.
[[nodiscard]] std::span<const std::string_view> rig_keys();

// Applies a rig file's object on top of `out` (so a caller can start from another rig). Every
// error names `where` (the file or "rig"), the key and the value. `out` is unchanged on error.
[[nodiscard]] std::optional<std::string> apply_rig_json(const nlohmann::json& obj,
                                                        std::string_view where, Rig& out);
// Parses a rig file's text (strict JSON: duplicate keys refused).
[[nodiscard]] std::optional<std::string> parse_rig_text(std::string_view text,
                                                        std::string_view where, Rig& out);
// Reads and parses a file; the error names the path.
[[nodiscard]] std::optional<std::string> load_rig_file(const std::string& path, Rig& out);
// The rig as a rig file (every key, so that reading it back gives the same rig).
[[nodiscard]] nlohmann::json to_json(const Rig& r);

}  // namespace rigdrive::rig
