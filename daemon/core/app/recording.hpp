// --record of rigdrived: the ring the RT thread fills, the file the non-RT thread writes.
#pragma once

#include <spdlog/spdlog.h>

#include <memory>

#include "rigdrive/daemon/record.hpp"

namespace rigdrive::daemon {

struct Recording {
  std::unique_ptr<RecordRing> ring;
  RecordWriter writer;
  bool error_logged = false;

  void drain() {
    if (!ring) return;
    (void)writer.drain(*ring);
    if (writer.failed() && !error_logged) {
      spdlog::error("--record: {} (recording stopped, the loop goes on)", writer.error());
      error_logged = true;
    }
  }
};

}  // namespace rigdrive::daemon
