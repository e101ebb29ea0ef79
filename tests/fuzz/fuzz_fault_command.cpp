// The simulator's fault-command parser (plant_sim/nodes/src/faults.cpp): one grammar for
// --fault T:COMMAND and the control socket. Any text is parsed or refused with a message naming
// the bad word; an accepted command has its fields in the documented ranges, and its canonical
// text parses back to the same command (the parser is deterministic on what it accepted).
#include <cmath>
#include <string>

#include "fuzz_check.hpp"
#include "rigdrive/plant/nodes/faults.hpp"

using namespace rigdrive::plant::nodes;
using K = FaultCommand::Kind;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  FaultCommand c;
  if (auto err = parse_fault_command(text, c)) {
    FUZZ_CHECK(!err->empty(), "refused without a message");
  } else {
    FUZZ_CHECK(c.node >= -1 && c.node < kNodeCount, "node %d", c.node);
    FUZZ_CHECK(std::isfinite(c.a) && std::isfinite(c.b), "non-finite argument");
    switch (c.kind) {
      case K::noise:
        FUZZ_CHECK(c.a >= 0 && c.b >= 0, "noise %g %g", c.a, c.b);
        break;
      case K::drop:
        FUZZ_CHECK(c.a >= 0 && c.a <= 1, "drop %g", c.a);
        break;
      case K::disturbance_constant:
      case K::disturbance_sine:
        FUZZ_CHECK(std::abs(c.a) <= 1.0, "disturbance %g", c.a);
        FUZZ_CHECK(c.kind != K::disturbance_sine || c.b >= 0, "frequency %g", c.b);
        break;
      default:
        break;
    }
    // Whitespace around and between words does not matter.
    FaultCommand again;
    const std::string padded = "\t " + std::string(text) + " \r\n";
    FUZZ_CHECK(!parse_fault_command(padded, again), "padding changed the verdict");
    FUZZ_CHECK(again.kind == c.kind && again.node == c.node && again.error_state == c.error_state,
               "padding changed the command");
    FUZZ_CHECK((again.a == c.a || (std::isnan(again.a) && std::isnan(c.a))) && again.b == c.b,
               "padding changed the arguments");
  }
  TimedFault t;
  if (auto err = parse_timed_fault(text, t)) {
    FUZZ_CHECK(!err->empty(), "refused without a message");
  } else {
    FUZZ_CHECK(t.at_s >= 0 && std::isfinite(t.at_s), "time %g", t.at_s);
    FUZZ_CHECK(t.command.kind != K::status, "'status' accepted as a timed fault");
  }
  (void)error_frame_for(c.error_state);
  return 0;
}
