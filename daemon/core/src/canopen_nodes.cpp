#include "rigdrive/daemon/canopen_nodes.hpp"

#include <time.h>

#include <cstdio>

#include "rigdrive/hal/canopen.hpp"
#include "rigdrive/hal/sdo.hpp"

namespace rigdrive::daemon {

namespace {
std::string hex(uint64_t v, int width) {
  char b[24];
  std::snprintf(b, sizeof b, "0x%0*llX", width, static_cast<unsigned long long>(v));
  return b;
}
}  // namespace

RelayBus::RelayBus(RtLoop& loop, uint8_t node)
    : loop_(loop), node_(node), refused_before_(loop.sdo_refused()) {
  while (loop_.pop_sdo_response()) {
  }
  loop_.copy_to_sdo(hal::cob_heartbeat(node_));
}

hal::SendResult RelayBus::send(const hal::CanFrame& frame) noexcept {
  if (!loop_.post_sdo_request(frame, hal::cob_sdo_tx(node_))) {
    ++counters_.tx_would_block;
    return hal::SendResult::would_block;
  }
  ++counters_.frames_out;
  return hal::SendResult::ok;
}

hal::ReceiveResult RelayBus::receive(hal::CanFrame& out, int64_t deadline_ns) noexcept {
  while (true) {
    if (const auto f = loop_.pop_sdo_response()) {
      out = *f;
      ++counters_.frames_in;
      return hal::ReceiveResult::frame;
    }
    // A refused frame or a stopped loop: nothing will come; the caller's deadline ends it.
    if (hal::monotonic_now_ns() >= deadline_ns) return hal::ReceiveResult::timeout;
    timespec ts{0, 200'000};
    ::nanosleep(&ts, nullptr);
  }
}

void CanopenNodes::record(hal::NodeRole role, const hal::BootResult& r, int64_t from_ns) {
  NodeBootState& s = state_[hal::index(role)];
  s.attempted = true;
  s.booted = r.ok;
  s.message = r.message;
  s.index = r.index;
  s.sub = r.sub;
  s.abort_code = r.abort_code;
  (r.ok ? s.boots : s.failures) += 1;
  s.busy_from_ns = from_ns;
  s.busy_until_ns = hal::monotonic_now_ns();
  if (r.ok && role == hal::NodeRole::drive) drive_boot_ = r;
}

hal::BootResult CanopenNodes::boot_on_bus(hal::CanBus& bus, hal::NodeRole role) {
  const int64_t from = hal::monotonic_now_ns();
  const hal::BootResult r = hal::boot_node(bus, cfg_[hal::index(role)]);
  record(role, r, from);
  return r;
}

hal::BootResult CanopenNodes::boot_through_loop(RtLoop& loop, hal::NodeRole role) {
  const int64_t from = hal::monotonic_now_ns();
  loop.set_node_booted(role, false);
  hal::NodeBootConfig c = cfg_[hal::index(role)];
  c.reset_communication = true;  // a known start whatever the node did since its boot-up
  // The relay adds up to two loop periods to every answer.
  c.sdo.timeout_ns += 2 * loop.period_ns();
  hal::BootResult r;
  {
    RelayBus bus(loop, c.node_id);
    r = hal::boot_node(bus, c);
    if (!r.ok && bus.refused()) {
      r.message = std::string(hal::to_string(role)) + " (node " + hex(c.node_id, 2) +
                  "): boot refused, the loop is RUNNING or STOPPING";
    }
  }
  if (r.ok && role == hal::NodeRole::drive && expected_rated_mnm_ != 0 &&
      (r.rated_torque_mnm != expected_rated_mnm_ ||
       r.max_torque_permille != expected_max_permille_)) {
    r.ok = false;
    r.message = std::string(hal::to_string(role)) + " (node " + hex(c.node_id, 2) +
                "): 0x6076/0x6072 now " + std::to_string(r.rated_torque_mnm) + " mN m / " +
                std::to_string(r.max_torque_permille) + " per mille, the loop runs with " +
                std::to_string(expected_rated_mnm_) + " / " +
                std::to_string(expected_max_permille_) + ": restart rigdrived";
  }
  record(role, r, from);
  if (r.ok) loop.set_node_booted(role, true);
  return r;
}

void CanopenNodes::apply_to(RtLoop& loop) const {
  for (const hal::NodeRole r : hal::kNodeRoles) loop.set_node_booted(r, state(r).booted);
}

bool CanopenNodes::on_event(RtLoop& loop, const LoopEvent& e) {
  if (e.kind != LoopEventKind::boot_up || e.a >= static_cast<uint32_t>(kNodeCount)) return false;
  const auto role = static_cast<hal::NodeRole>(e.a);
  const NodeBootState& s = state(role);
  // The boot-up that answers our own reset communication is part of that boot.
  if (e.t_ns >= s.busy_from_ns && e.t_ns <= s.busy_until_ns) return false;
  (void)boot_through_loop(loop, role);
  return true;
}

std::optional<hal::NodeRole> CanopenNodes::retry_failed(RtLoop& loop, int64_t now_ns,
                                                        int64_t retry_after_ns) {
  if (retry_after_ns <= 0) return std::nullopt;
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const NodeBootState& s = state(r);
    if (s.booted || !s.attempted || now_ns - s.busy_until_ns < retry_after_ns) continue;
    ++state_[hal::index(r)].retries;
    (void)boot_through_loop(loop, r);
    return r;
  }
  return std::nullopt;
}

bool CanopenNodes::all_booted() const {
  for (const NodeBootState& s : state_) {
    if (!s.booted) return false;
  }
  return true;
}

nlohmann::json CanopenNodes::to_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const NodeBootState& s = state(r);
    nlohmann::json n{{"booted", s.booted},   {"boots", s.boots},     {"failures", s.failures},
                     {"retries", s.retries}, {"message", s.message}, {"abort_code", nullptr},
                     {"object", nullptr}};
    if (s.index != 0) n["object"] = hex(s.index, 4) + "sub" + std::to_string(s.sub);
    if (s.abort_code != 0) n["abort_code"] = hal::describe_sdo_abort(s.abort_code);
    j[std::string(hal::to_string(r))] = n;
  }
  return j;
}

}  // namespace rigdrive::daemon
