#pragma once
// Subcommands of rigdrive-sim. Each takes its arguments (after the subcommand name) and the
// output streams, and returns the process exit code (0 ok, 1 run failed, 2 bad usage).

#include <fstream>
#include <iomanip>
#include <ostream>
#include <span>
#include <string>
#include <string_view>

#include "rigdrive/plant/runner.hpp"

namespace rigdrive::plant::app {

using Args = std::span<const std::string>;

int offline_command(Args args, std::ostream& out, std::ostream& err);
void offline_usage(std::ostream& os);

int run_command(Args args, std::ostream& out, std::ostream& err);  // run_command.cpp

// The first steps every subcommand takes.
// --help or -h anywhere among the arguments.
[[nodiscard]] inline bool asks_for_help(Args args) {
  for (const auto& a : args) {
    if (a == "--help" || a == "-h") return true;
  }
  return false;
}
// A bad command line: "rigdrive-sim NAME: PROBLEM", the usage, exit code 2.
[[nodiscard]] inline int usage_error(std::string_view name, const std::string& problem,
                                     void (*usage)(std::ostream&), std::ostream& err) {
  err << "rigdrive-sim " << name << ": " << problem << '\n';
  usage(err);
  return 2;
}
// Opens the --csv file and writes its header; false (with the message on err) when it cannot.
[[nodiscard]] inline bool open_csv(std::ofstream& csv, const std::string& path, int precision,
                                   std::string_view name, std::ostream& err) {
  csv.open(path);
  if (!csv) {
    err << "rigdrive-sim " << name << ": cannot open --csv file '" << path << "'\n";
    return false;
  }
  csv << std::setprecision(precision) << csv_header() << '\n';
  return true;
}

}  // namespace rigdrive::plant::app
