// Strict JSON input for configuration and state files: one parse that never throws, rejects
// duplicate object keys (nlohmann keeps the last one silently) and names where a problem is as
// a dotted path ("loop.period_us", "plant.x0[3]"). File reading is separate (read_text_file),
// so the parsers can be driven from memory (tests, fuzzers).
#pragma once

#include <cerrno>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace rigdrive::common {

struct JsonError {
  std::string path;     // dotted path of the offending key ("" = the document / unknown)
  std::string message;  // what is wrong, without the path
  // "path: message", or just the message when there is no path.
  [[nodiscard]] std::string text() const { return path.empty() ? message : path + ": " + message; }
};

namespace detail {

struct JsonFrame {
  bool object = false;
  std::set<std::string> keys;  // objects: keys seen so far
  std::string key;             // objects: the current key
  std::size_t count = 0;       // arrays: elements started so far
};

inline std::string json_path(const std::vector<JsonFrame>& stack) {
  std::string p;
  for (const JsonFrame& f : stack) {
    if (f.object) {
      if (f.key.empty() && f.keys.empty()) continue;
      if (!p.empty()) p += '.';
      p += f.key;
    } else if (f.count > 0) {
      p += '[' + std::to_string(f.count - 1) + ']';
    }
  }
  return p;
}

// nlohmann's messages start with "[json.exception.parse_error.101] "; the class name is noise.
inline std::string strip_exception_id(const char* what) {
  std::string s = what;
  if (!s.empty() && s[0] == '[') {
    const auto close = s.find("] ");
    if (close != std::string::npos) s.erase(0, close + 2);
  }
  return s;
}

}  // namespace detail

// Parses text as one JSON document into out. Returns nullopt, or the first problem: a syntax
// error (with nlohmann's line/column), a number that does not fit a double (1e400), or a
// duplicate key (named by its path). Comments (// and /* */) are accepted when allow_comments.
inline std::optional<JsonError> parse_json_strict(std::string_view text, nlohmann::json& out,
                                                  bool allow_comments = false) {
  using nlohmann::json;
  std::vector<detail::JsonFrame> stack;
  std::optional<JsonError> duplicate;
  auto on_child = [&stack] {
    if (!stack.empty() && !stack.back().object) ++stack.back().count;
  };
  const json::parser_callback_t cb = [&](int /*depth*/, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
        on_child();
        stack.push_back({true, {}, {}, 0});
        break;
      case json::parse_event_t::array_start:
        on_child();
        stack.push_back({false, {}, {}, 0});
        break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!stack.empty()) stack.pop_back();
        break;
      case json::parse_event_t::key:
        if (!stack.empty() && parsed.is_string()) {
          detail::JsonFrame& f = stack.back();
          f.key = parsed.get<std::string>();
          if (!f.keys.insert(f.key).second && !duplicate)
            duplicate = JsonError{detail::json_path(stack), "duplicate key"};
        }
        break;
      case json::parse_event_t::value:
        on_child();
        break;
    }
    return true;
  };
  try {
    out = json::parse(text.begin(), text.end(), cb, /*allow_exceptions=*/true, allow_comments);
  } catch (const json::out_of_range& e) {
    // 406: a number literal beyond the range of a double (e.g. 1e400). Inside an array the
    // failing element is the next one (its value event never came).
    out = json();
    on_child();
    return JsonError{detail::json_path(stack),
                     "number out of range: " + detail::strip_exception_id(e.what())};
  } catch (const json::exception& e) {
    out = json();
    const std::string where = detail::json_path(stack);
    return JsonError{"", "not valid JSON" +
                             (where.empty() ? std::string() : " (after " + where + ")") + ": " +
                             detail::strip_exception_id(e.what())};
  }
  if (duplicate) {
    out = json();
    return duplicate;
  }
  return std::nullopt;
}

// Reads a whole regular file of at most max_bytes. Returns nullopt, or an error text naming the
// file and the reason (errno text, "larger than N bytes"); *errnum gets the errno (0 if none).
inline std::optional<std::string> read_text_file(const std::string& path, std::size_t max_bytes,
                                                 std::string& out, int* errnum = nullptr) {
  out.clear();
  if (errnum != nullptr) *errnum = 0;
  std::FILE* f = std::fopen(path.c_str(), "rbe");
  if (f == nullptr) {
    const int e = errno;
    if (errnum != nullptr) *errnum = e;
    return "cannot read '" + path + "': " + std::strerror(e);
  }
  std::optional<std::string> err;
  char buf[4096];
  for (;;) {
    const std::size_t n = std::fread(buf, 1, sizeof buf, f);
    out.append(buf, n);
    if (out.size() > max_bytes) {
      err = "'" + path + "' is larger than " + std::to_string(max_bytes) + " bytes";
      break;
    }
    if (n < sizeof buf) {
      if (std::ferror(f) != 0) {
        const int e = errno;
        if (errnum != nullptr) *errnum = e;
        err = "cannot read '" + path + "': " + std::strerror(e);
      }
      break;
    }
  }
  std::fclose(f);
  if (err) out.clear();
  return err;
}

}  // namespace rigdrive::common
