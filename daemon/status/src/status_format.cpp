#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <rigdrive/daemon/status_format.hpp>
#include <string_view>
#include <vector>

namespace rigdrive::daemon {
namespace {

using nlohmann::json;

// Shown first, in this order, when present at the top level: what an operator looks for.
constexpr std::array<std::string_view, 15> kPreferred{
    "state", "fault", "fault_cause",  "armed",        "uptime_s", "x",   "x_r",  "e",
    "u",     "u_nm",  "theta_f_norm", "theta_g_norm", "timing",   "bus", "nodes"};

int rank(const std::string& key) {
  auto it = std::find(kPreferred.begin(), kPreferred.end(), key);
  return it == kPreferred.end() ? static_cast<int>(kPreferred.size())
                                : static_cast<int>(it - kPreferred.begin());
}

bool is_flat_array(const json& v) {
  return v.is_array() &&
         std::all_of(v.begin(), v.end(), [](const json& e) { return e.is_primitive(); });
}

bool is_inline(const json& v) {
  return v.is_primitive() || is_flat_array(v) || v.empty();
}

std::string inline_value(const json& v) {
  if (v.is_primitive()) return format_scalar(v);
  if (v.empty()) return v.is_array() ? "[]" : "{}";
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + format_scalar(v[i]);
  return s + "]";
}

void render(const json& v, int indent, std::string& out);

// Terminal columns of UTF-8 text (labels hold Θ and ‖, wider in bytes than on screen).
std::size_t columns(const std::string& s) {
  std::size_t n = 0;
  for (unsigned char ch : s) n += (ch & 0xC0) != 0x80;
  return n;
}

void render_object(const json& obj, int indent, bool top, std::string& out) {
  std::vector<std::string> keys;
  for (auto it = obj.begin(); it != obj.end(); ++it) keys.push_back(it.key());
  // Preferred keys first (top level only), then inline values before sections, by name.
  std::stable_sort(keys.begin(), keys.end(), [&](const std::string& a, const std::string& b) {
    int ra = top ? rank(a) : 0, rb = top ? rank(b) : 0;
    if (ra != rb) return ra < rb;
    bool ia = is_inline(obj[a]), ib = is_inline(obj[b]);
    if (ia != ib) return ia;
    return a < b;
  });
  std::size_t width = 0;
  for (const auto& k : keys) {
    if (is_inline(obj[k])) width = std::max(width, columns(display_label(k)));
  }
  const std::string pad(static_cast<std::size_t>(indent), ' ');
  for (const auto& k : keys) {
    const json& v = obj[k];
    std::string label = display_label(k);
    if (is_inline(v)) {
      std::size_t cols = columns(label);
      out += pad + label + ":" + std::string(width > cols ? width - cols + 1 : 1, ' ') +
             inline_value(v) + "\n";
    } else {
      out += pad + label + ":\n";
      render(v, indent + 2, out);
    }
  }
}

void render(const json& v, int indent, std::string& out) {
  const std::string pad(static_cast<std::size_t>(indent), ' ');
  if (v.is_object()) {
    render_object(v, indent, false, out);
  } else if (v.is_array() && !is_flat_array(v)) {
    for (const json& e : v) {
      if (is_inline(e)) {
        out += pad + "- " + inline_value(e) + "\n";
      } else if (e.is_object() && std::all_of(e.begin(), e.end(), is_inline)) {
        // A list of flat records (nodes, ...): one line each reads best.
        std::string row;
        for (auto it = e.begin(); it != e.end(); ++it) {
          row +=
              (row.empty() ? "" : ", ") + display_label(it.key()) + ": " + inline_value(it.value());
        }
        out += pad + "- " + row + "\n";
      } else {
        out += pad + "-\n";
        render(e, indent + 2, out);
      }
    }
  } else {
    out += pad + inline_value(v) + "\n";
  }
}

}  // namespace

std::string display_label(const std::string& key) {
  if (key == "theta_f_norm") return "‖Θ_f‖";
  if (key == "theta_g_norm") return "‖Θ_g‖";
  // A unit suffix becomes "[unit]": uptime_s → uptime [s], period_us → period [us].
  static constexpr std::array<std::string_view, 6> kUnits{"_s", "_ms", "_us", "_ns", "_hz", "_nm"};
  for (std::string_view u : kUnits) {
    if (key.size() > u.size() && key.compare(key.size() - u.size(), u.size(), u) == 0) {
      return key.substr(0, key.size() - u.size()) + " [" + std::string(u.substr(1)) + "]";
    }
  }
  return key;
}

std::string format_scalar(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) {
    double d = v.get<double>();
    if (!std::isfinite(d)) return std::isnan(d) ? "nan" : (d > 0 ? "inf" : "-inf");
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.6g", d);
    return buf;
  }
  if (v.is_null()) return "-";
  return v.dump();
}

std::string render_json(const json& value) {
  std::string out;
  if (value.is_object()) {
    render_object(value, 0, true, out);
  } else {
    render(value, 0, out);
  }
  return out;
}

}  // namespace rigdrive::daemon
