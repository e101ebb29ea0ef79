// CiA 402 (hal/src/canopen/cia402.cpp): the drive-side state machine under any sequence of
// controlwords, torques, ticks and faults, and the master's next_controlword driving it.
// Properties: the statusword always decodes back to the drive's state; torque only in
// operation enabled and within the clamp; every state change by a controlword is a row of the
// transition table; from any state the master reaches its goal within a few cycles (or the drive
// stays in fault when the goal does not clear faults).
#include "fuzz_check.hpp"
#include "rigdrive/hal/canopen/cia402.hpp"

using namespace rigdrive::hal::cia402;

namespace {
bool faulted(State s) {
  return s == State::fault || s == State::fault_reaction_active;
}

void check_invariants(const Drive& d, int16_t max_torque) {
  const auto back = state_from_statusword(d.statusword());
  FUZZ_CHECK(back && *back == d.state(), "statusword 0x%04x does not decode to state %d",
             d.statusword(), static_cast<int>(d.state()));
  FUZZ_CHECK(d.torque_permille() == 0 || d.state() == State::operation_enabled,
             "torque %d in state %d", d.torque_permille(), static_cast<int>(d.state()));
  FUZZ_CHECK(d.torque_permille() <= max_torque && d.torque_permille() >= -max_torque,
             "torque %d beyond the clamp %d", d.torque_permille(), max_torque);
  FUZZ_CHECK(!to_string(d.state()).empty(), "state name");
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  rigdrive::fuzz::Bytes in(data, size);
  // Pure functions on any value.
  const uint16_t sw_any = in.u16();
  const uint16_t cw_any = in.u16();
  const uint16_t cw_prev = in.u16();
  (void)state_from_statusword(sw_any);
  FUZZ_CHECK(!to_string(decode_command(cw_any, cw_prev)).empty(), "command name");
  for (int g = 0; g <= static_cast<int>(Goal::fault_reset); ++g) {
    const uint16_t cw = next_controlword(sw_any, static_cast<Goal>(g), cw_prev);
    // The master never sends a fault reset edge unless it asked for one.
    FUZZ_CHECK(static_cast<Goal>(g) == Goal::fault_reset || (cw & kCwFaultReset) == 0,
               "goal %d sent bit 7 (0x%04x)", g, cw);
  }

  Drive::Config cfg;
  cfg.rpdo_timeout_ns = (in.u8() & 1) ? 0 : 1'000'000 * int64_t{1 + in.u8()};
  cfg.max_torque_permille = static_cast<int16_t>(in.u16() % 10001);
  Drive d(cfg);
  check_invariants(d, cfg.max_torque_permille);
  int64_t now = 0;
  uint16_t last_cw = 0;
  // Phase 1: whatever the input says, one operation per byte.
  for (int step = 0; step < 64 && !in.empty(); ++step) {
    const uint8_t op = in.u8();
    const State before = d.state();
    switch (op % 5) {
      case 0:
        d.power_on();
        break;
      case 1:
      case 2: {
        const uint16_t cw = in.u16();
        const auto torque = static_cast<int16_t>(in.u16());
        const Command c = decode_command(cw, last_cw);
        d.on_rpdo(cw, torque, now);
        last_cw = cw;
        if (d.state() != before) {
          const auto t = find_transition(before, c);
          FUZZ_CHECK(t && t->to == d.state(), "state %d -> %d by command %d is not in the table",
                     static_cast<int>(before), static_cast<int>(d.state()), static_cast<int>(c));
        }
        break;
      }
      case 3:
        now += int64_t{in.u16()} * 1000;
        d.tick(now);
        break;
      case 4:
        d.raise_fault(in.u16());
        FUZZ_CHECK(faulted(d.state()), "raise_fault left state %d", static_cast<int>(d.state()));
        break;
    }
    check_invariants(d, cfg.max_torque_permille);
    (void)d.take_emcy();
  }
  // Phase 2: the master drives toward a goal (RPDOs every cycle, so no watchdog timeout).
  const auto goal = static_cast<Goal>(in.u8() % (static_cast<int>(Goal::fault_reset) + 1));
  d.power_on();
  const bool was_faulted = faulted(d.state());
  for (int cycle = 0; cycle < 8; ++cycle) {
    const uint16_t cw = next_controlword(d.statusword(), goal, last_cw);
    d.on_rpdo(cw, static_cast<int16_t>(cfg.max_torque_permille), now);
    last_cw = cw;
    d.tick(now);
    check_invariants(d, cfg.max_torque_permille);
  }
  const State s = d.state();
  const bool stays_faulted = was_faulted && goal != Goal::fault_reset;
  if (stays_faulted) {
    FUZZ_CHECK(s == State::fault, "goal %d: a fault must not be cleared implicitly (state %d)",
               static_cast<int>(goal), static_cast<int>(s));
  } else {
    State want = State::switch_on_disabled;
    switch (goal) {
      case Goal::operation_enabled:
        want = State::operation_enabled;
        break;
      case Goal::switched_on:
        want = State::switched_on;
        break;
      case Goal::ready:
        want = State::ready_to_switch_on;
        break;
      case Goal::disabled:
        want = State::switch_on_disabled;
        break;
      case Goal::fault_reset:
        want = State::ready_to_switch_on;
        break;
      case Goal::quick_stop:
        want = s;
        break;  // checked below
    }
    if (goal == Goal::quick_stop) {
      FUZZ_CHECK(s == State::quick_stop_active || s == State::switch_on_disabled,
                 "quick stop ended in state %d", static_cast<int>(s));
      FUZZ_CHECK(d.torque_permille() == 0, "torque after quick stop");
    } else {
      FUZZ_CHECK(s == want, "goal %d from the fuzzed state ended in %d, wanted %d",
                 static_cast<int>(goal), static_cast<int>(s), static_cast<int>(want));
    }
  }
  return 0;
}
