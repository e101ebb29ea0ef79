// rigdrive-sim: the plant simulator. Subcommands are dispatched from one table; each lives in
// its own file (offline.cpp: no bus; later run_*.cpp: on the CAN bus).

#include <array>
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "commands.hpp"

namespace {

struct Subcommand {
  std::string_view name;
  std::string_view summary;
  int (*run)(rigdrive::plant::app::Args, std::ostream&, std::ostream&);
};

constexpr std::array kSubcommands{
    Subcommand{"offline", "run the 4-DOF model with no bus, print metrics",
               &rigdrive::plant::app::offline_command},
    Subcommand{"run", "emulate the rig's CAN nodes over the model on a bus (vcan0, can0)",
               &rigdrive::plant::app::run_command},
};

void usage(std::ostream& os) {
  os << "usage: rigdrive-sim <subcommand> [options]   (rigdrive-sim <subcommand> --help)\n"
        "subcommands:\n";
  for (const auto& s : kSubcommands) os << "  " << s.name << "  " << s.summary << '\n';
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty()) {
    std::cerr << "rigdrive-sim: missing subcommand\n";
    usage(std::cerr);
    return 2;
  }
  if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    usage(std::cout);
    return 0;
  }
  for (const auto& s : kSubcommands) {
    if (args[0] == s.name) {
      return s.run(rigdrive::plant::app::Args(args).subspan(1), std::cout, std::cerr);
    }
  }
  std::cerr << "rigdrive-sim: unknown subcommand '" << args[0] << "'\n";
  usage(std::cerr);
  return 2;
}
