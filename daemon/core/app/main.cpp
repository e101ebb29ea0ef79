// rigdrived: the drilling-rig drive controller daemon. All logic lives in rigdrive_daemon_core.
#include <span>

#include "daemon.hpp"

int main(int argc, char** argv) {
  return rigdrive::daemon::run_daemon(
      std::span<const char* const>(argv, static_cast<std::size_t>(argc)));
}
