// Command-line options as a table: name, metavar, help and what the value does. One parser and
// one usage printer for rigdrive-sim (offline, run), rigdrived and the rigdrive CLI; each tool
// keeps its own words through CliStyle, so their messages are what they always were.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iomanip>
#include <optional>
#include <ostream>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace rigdrive::common {

using CliError = std::optional<std::string>;

template <typename Target>
struct CliOption {
  std::string_view name;     // "--duration"
  std::string_view metavar;  // "S"; empty: a flag, which takes no value
  std::string_view help;
  std::function<CliError(Target&, std::string_view value)> apply;  // value "" for a flag
  bool stops = false;  // nothing after this option is parsed (--help)
};

struct CliStyle {
  bool inline_values = true;       // "--name=value" is accepted
  bool metavar_in_missing = true;  // "option --x needs a value (S)" rather than "--x needs a value"
  bool empty_is_missing = false;   // an empty value counts as none
  std::string_view unknown = "unknown argument";  // "<unknown> '<argument>'"
  bool negative_numbers_positional = false;       // "-5" goes to the positional handler
};

// An argument that is not an option (does not start with '-'): handled by the tool (a
// subcommand's name); nullptr: an unknown argument.
template <typename Target>
using CliPositional = std::function<CliError(Target&, std::string_view)>;

// Applies the options in order (each applied as it comes, so later ones win). The first
// problem is returned, naming the option.
template <typename Target, typename Arg>
CliError parse_options(std::span<const Arg> args, const std::vector<CliOption<Target>>& table,
                       Target& target, const CliStyle& style = {},
                       const std::type_identity_t<CliPositional<Target>>& positional = nullptr) {
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string_view a = args[i];
    std::optional<std::string_view> inline_value;
    if (const auto eq = a.find('=');
        style.inline_values && a.starts_with("--") && eq != std::string_view::npos) {
      inline_value = a.substr(eq + 1);
      a = a.substr(0, eq);
    }
    const CliOption<Target>* opt = nullptr;
    for (const auto& o : table) {
      if (o.name == a) opt = &o;
    }
    if (opt == nullptr) {
      const bool negative_number = style.negative_numbers_positional && a.size() > 1 &&
                                   a[0] == '-' && a[1] >= '0' && a[1] <= '9';
      if (positional && (!a.starts_with("-") || negative_number)) {
        if (auto e = positional(target, a)) return e;
        continue;
      }
      return std::string(style.unknown) + " '" + std::string(args[i]) + "'";
    }
    auto missing = [&] {
      return style.metavar_in_missing
                 ? "option " + std::string(a) + " needs a value (" + std::string(opt->metavar) + ")"
                 : std::string(a) + " needs a value";
    };
    std::string_view value;
    if (opt->metavar.empty()) {
      if (inline_value) return "option " + std::string(a) + " takes no value";
    } else if (inline_value) {
      value = *inline_value;
    } else if (i + 1 < args.size()) {
      value = args[++i];
    } else {
      return missing();
    }
    if (!opt->metavar.empty() && style.empty_is_missing && value.empty()) return missing();
    if (auto e = opt->apply(target, value)) return e;
    if (opt->stops) break;
  }
  return std::nullopt;
}

// One line per option: "  NAME METAVAR" padded to `width`, then the help.
template <typename Target>
void print_options(std::ostream& os, const std::vector<CliOption<Target>>& table, int width = 28) {
  for (const auto& o : table) {
    os << "  " << std::left << std::setw(width)
       << (std::string(o.name) + " " + std::string(o.metavar)) << o.help << '\n';
  }
}

// "WHAT: not a finite number: 'TEXT'" unless TEXT is one.
inline CliError parse_finite(std::string_view text, std::string_view what, double& out) {
  const auto* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, out);
  if (text.empty() || ec != std::errc() || ptr != end || !std::isfinite(out)) {
    return std::string(what) + ": not a finite number: '" + std::string(text) + "'";
  }
  return std::nullopt;
}

}  // namespace rigdrive::common
