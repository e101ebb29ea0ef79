// Human-readable rendering of status/config/command results for the CLI. Knows a few
// well-known keys (state first, Θ norms with their symbols) and renders any other key
// generically, so new status fields show up without touching the CLI.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace rigdrive::daemon {

// Label for a key: "theta_f_norm" → "‖Θ_f‖", "uptime_s" → "uptime [s]", others unchanged.
std::string display_label(const std::string& key);
// A scalar: integers exactly, floats with 6 significant digits, strings unquoted.
std::string format_scalar(const nlohmann::json& value);
// Indented "label: value" lines; well-known top-level keys first, then scalars, then
// sections (objects), alphabetically. Ends with '\n' unless empty.
std::string render_json(const nlohmann::json& value);

}  // namespace rigdrive::daemon
