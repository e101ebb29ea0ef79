// Strict reading of one JSON object section: typed, range-checked getters that name the key
// (dotted path) in every problem, and finish(), which refuses every key nobody asked for (typos
// must not be silently ignored). Error is the exception thrown, constructed from (key, problem):
// rigdrived's ConfigError, the simulator's own. Used for rigdrived's config and rigdrive-sim's.
#pragma once

#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>

namespace rigdrive::common {

// "integer" for integers, else nlohmann's name ("number", "string", "object", ...).
inline std::string json_type_name(const nlohmann::json& v) {
  if (v.is_number_integer()) return "integer";
  return v.type_name();
}

template <typename Error>
class JsonSection {
 public:
  using json = nlohmann::json;

  JsonSection(const json& doc, std::string path) : path_(std::move(path)) {
    if (!doc.is_object()) throw Error(path_, "must be an object, got " + json_type_name(doc));
    obj_ = &doc;
  }

  // Each getter leaves `out` alone when the key is absent and returns whether it was there.
  template <typename Int>
  bool integer(const char* key, Int& out, int64_t lo, int64_t hi) {
    const json* v = find(key);
    if (v == nullptr) return false;
    if (!v->is_number_integer())
      throw Error(name(key), "must be an integer, got " + json_type_name(*v));
    if (v->is_number_unsigned() && v->template get<uint64_t>() > static_cast<uint64_t>(hi))
      throw Error(name(key), "out of range: " + v->dump() + " (allowed " + std::to_string(lo) +
                                 ".." + std::to_string(hi) + ")");
    const int64_t x = v->template get<int64_t>();
    if (x < lo || x > hi)
      throw Error(name(key), "out of range: " + std::to_string(x) + " (allowed " +
                                 std::to_string(lo) + ".." + std::to_string(hi) + ")");
    out = static_cast<Int>(x);
    return true;
  }

  bool number(const char* key, double& out, double lo, double hi) {
    const json* v = find(key);
    if (v == nullptr) return false;
    if (!v->is_number()) throw Error(name(key), "must be a number, got " + json_type_name(*v));
    const double x = v->template get<double>();
    if (!std::isfinite(x) || x < lo || x > hi) {
      std::ostringstream s;
      s << "out of range: " << x << " (allowed " << lo << ".." << hi << ")";
      throw Error(name(key), s.str());
    }
    out = x;
    return true;
  }

  bool boolean(const char* key, bool& out) {
    const json* v = find(key);
    if (v == nullptr) return false;
    if (!v->is_boolean())
      throw Error(name(key), "must be true or false, got " + json_type_name(*v));
    out = v->template get<bool>();
    return true;
  }

  bool string(const char* key, std::string& out, bool allow_empty = false) {
    const json* v = find(key);
    if (v == nullptr) return false;
    if (!v->is_string()) throw Error(name(key), "must be a string, got " + json_type_name(*v));
    std::string s = v->template get<std::string>();
    if (s.empty() && !allow_empty) throw Error(name(key), "must not be empty");
    out = std::move(s);
    return true;
  }

  // Any value (caller checks it); nullptr when absent.
  const json* find_value(const char* key) { return find(key); }

  // Nested object; nullptr when absent.
  const json* object(const char* key) {
    const json* v = find(key);
    if (v != nullptr && !v->is_object())
      throw Error(name(key), "must be an object, got " + json_type_name(*v));
    return v;
  }

  void finish() const {
    for (const auto& [k, v] : obj_->items()) {
      if (seen_.count(k) == 0) throw Error(name(k), "unknown key");
    }
  }

  [[nodiscard]] std::string name(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

 private:
  const json* find(const char* key) {
    seen_.insert(key);
    const auto it = obj_->find(key);
    return it == obj_->end() ? nullptr : &*it;
  }

  const json* obj_ = nullptr;
  std::string path_;
  std::set<std::string> seen_;
};

}  // namespace rigdrive::common
