#include "rigdrive/hal/master/master.hpp"

#include <algorithm>
#include <variant>

#include "rigdrive/hal/codec/bus_budget.hpp"

namespace rigdrive::hal {

namespace {
int64_t monotonic_now(void*) {
  return monotonic_now_ns();
}
}  // namespace

Master::Master(const MasterParams& p, CanBus& bus, MasterHooks hooks) noexcept
    : ids_(p.ids),
      present_(p.nodes),
      heartbeat_timeout_ns_(p.heartbeat_timeout_ns),
      master_hb_ns_(p.master_heartbeat_ns),
      bus_(bus),
      hooks_(hooks),
      codec_(p.ids),
      drive_(p.ids, p.torque_scale) {
  if (hooks_.now_ns == nullptr) hooks_.now_ns = &monotonic_now;
}

int64_t Master::now() const noexcept {
  return hooks_.now_ns(hooks_.ctx);
}

void Master::emit(const MasterEvent& e) noexcept {
  if (hooks_.on_event != nullptr) hooks_.on_event(hooks_.ctx, e);
}

void Master::send(const CanFrame& f, int64_t t_ns) noexcept {
  const SendResult r = bus_.send(f);
  if (r != SendResult::ok) {
    ++send_failures_;
    emit({MasterEventKind::send_failed, t_ns, static_cast<uint32_t>(r), f.id});
    return;
  }
  wire_bits_ += static_cast<uint64_t>(can_frame_bits(f.dlc));
}

void Master::relay_sdo(bool allowed, int64_t t_ns) noexcept {
  if (const auto request = relay_.next_request(allowed)) send(*request, t_ns);
}

void Master::post_torque_unit(uint32_t rated_mnm, uint16_t max_permille) noexcept {
  posted_torque_unit_.store(
      (uint64_t{1} << 63) | (uint64_t{rated_mnm} << 16) | uint64_t{max_permille},
      std::memory_order_release);
}

void Master::take_torque_unit() noexcept {
  if (posted_torque_unit_.load(std::memory_order_relaxed) == 0) return;
  const uint64_t v = posted_torque_unit_.exchange(0, std::memory_order_acq_rel);
  if (v == 0) return;
  scaling::TorqueScale s;
  s.rated_nm = static_cast<double>((v >> 16) & 0xFFFFFFFFu) * 1e-3;
  s.max_permille = static_cast<int16_t>(std::min<uint64_t>(v & 0xFFFFu, 32767));
  drive_.set_torque_scale(s);
}

void Master::send_sync(uint8_t counter, int64_t t_ns) noexcept {
  take_torque_unit();
  sync_t_ns_ = now();
  send(encode(SyncMessage{counter}), t_ns);
  if (master_hb_ns_ > 0 && t_ns - last_master_hb_ns_ >= master_hb_ns_) {
    send(encode(HeartbeatMessage{ids_.master, NmtState::operational}), t_ns);
    last_master_hb_ns_ = t_ns;
  }
}

void Master::write(cia402::Goal goal, double torque_nm, int64_t t_ns) noexcept {
  take_torque_unit();
  send(drive_.write(goal, torque_nm), t_ns);
}

bool Master::any_not_operational() const noexcept {
  return std::any_of(kNodeRoles.begin(), kNodeRoles.end(), [this](NodeRole r) {
    return present_.has(r) &&
           nodes_[index(r)].nmt_state != static_cast<uint8_t>(NmtState::operational);
  });
}

// A node that booted after our NMT start (a restarted simulator, a drive power-cycled while we
// enable) reports pre-operational in its heartbeat and would wait forever: repeat the start, at
// most every kNmtRetryCycles, as a CANopen master does for a node that reboots.
void Master::maintain_nmt(bool start_now, bool retry, uint64_t cycle, int64_t t_ns) noexcept {
  // An NMT start would put a node that is not booted by SDO into operation with its own mapping.
  if (!all_booted()) return;
  const bool retry_due =
      retry && any_not_operational() && cycle - last_nmt_start_cycle_ >= kNmtRetryCycles;
  if (start_now || retry_due) {
    send(encode(NmtMessage{NmtCommand::start, kNmtAllNodes}), t_ns);
    last_nmt_start_cycle_ = cycle;
  }
}

bool Master::samples_complete() const noexcept {
  const DriveSignals& d = drive_.signals();
  return d.status_fresh && d.motion_fresh &&
         (!present_.has(NodeRole::encoder) || encoder_.signals().fresh) &&
         (!present_.has(NodeRole::displacement) || displacement_.signals().fresh);
}

bool Master::read(int64_t until_ns, int64_t t_ns) noexcept {
  drive_.begin_cycle();
  encoder_.begin_cycle();
  displacement_.begin_cycle();
  bool ok = true;
  CanFrame frame;
  while (!samples_complete()) {
    const ReceiveResult r = bus_.receive(frame, until_ns);
    if (r == ReceiveResult::timeout) break;
    if (r == ReceiveResult::error) {
      ++receive_errors_;
      emit({MasterEventKind::receive_error, t_ns, static_cast<uint32_t>(bus_.last_error()), 0});
      ok = false;
      break;
    }
    handle(frame, now());
  }
  // Frames that arrived after the set was complete (heartbeats, EMCY) without waiting.
  for (int i = 0; i < 16 && bus_.receive(frame, 0) == ReceiveResult::frame; ++i)
    handle(frame, now());
  return ok;
}

int Master::role_of(uint8_t id) const noexcept {
  for (const NodeRole r : kNodeRoles) {
    if (present_.has(r) && id == node_id(ids_, r)) return static_cast<int>(index(r));
  }
  return -1;
}

void Master::mark_operational(NodeRole r) noexcept {
  nodes_[index(r)].nmt_state = static_cast<uint8_t>(NmtState::operational);
}

void Master::on_heartbeat(const HeartbeatMessage& hb, int64_t now_ns) noexcept {
  const int n = role_of(hb.node);
  if (n < 0) return;
  NodeStatus& node = nodes_[static_cast<std::size_t>(n)];
  node.last_heartbeat_ns = now_ns;
  node.nmt_state = static_cast<uint8_t>(hb.state);
  if (hb.state == NmtState::boot_up) {
    ++node.boot_ups;
    emit({MasterEventKind::boot_up, now_ns, static_cast<uint32_t>(n), 0});
  }
}

void Master::on_emcy(const EmcyMessage& em, int64_t now_ns) noexcept {
  const int n = role_of(em.node);
  if (n < 0) return;
  NodeStatus& node = nodes_[static_cast<std::size_t>(n)];
  node.last_emcy_code = em.error_code;
  ++node.emcys;
  // 0x0000 is "error reset": the node says its error is gone.
  emcy_active_ = em.error_code != cia402::kEmcyErrorReset;
  emit({MasterEventKind::emcy, now_ns, static_cast<uint32_t>(n), em.error_code});
}

void Master::handle(const CanFrame& f, int64_t now_ns) noexcept {
  wire_bits_ += static_cast<uint64_t>(can_frame_bits(f.dlc));
  if (relay_.take(f)) return;  // an SDO answer for the non-RT client
  Message m;
  if (codec_.decode(f, m) != DecodeError::ok) return;  // counted by the codec
  // A sensor PDO received before this cycle's SYNC went out answers an earlier SYNC (it came too
  // late for its own cycle): taking it would feed the loop a sample one period old, for good if
  // the node keeps lagging. It is dropped and counted; the node counts as missing this cycle
  // unless its fresh answer arrives.
  const bool sensor_pdo =
      std::holds_alternative<DriveTpdo1>(m) || std::holds_alternative<DriveTpdo2>(m) ||
      std::holds_alternative<EncoderTpdo>(m) || std::holds_alternative<DisplacementTpdo>(m);
  if (sensor_pdo && f.rx_timestamp_ns != 0 && f.rx_timestamp_ns < sync_t_ns_) {
    ++stale_pdos_;
    return;
  }
  if (const auto* hb = std::get_if<HeartbeatMessage>(&m)) {
    on_heartbeat(*hb, now_ns);
    return;
  }
  if (const auto* em = std::get_if<EmcyMessage>(&m)) {
    on_emcy(*em, now_ns);
    return;
  }
  // Each PDO to its node's driver.
  auto to_driver = [&](const auto* pdo, auto& driver, NodeRole role) {
    if (pdo == nullptr) return false;
    if (!present_.has(role)) return true;  // a role the rig does not have: not ours to take
    driver.on_pdo(*pdo, now_ns);
    mark_operational(role);
    return true;
  };
  (void)(to_driver(std::get_if<DriveTpdo1>(&m), drive_, NodeRole::drive) ||
         to_driver(std::get_if<DriveTpdo2>(&m), drive_, NodeRole::drive) ||
         to_driver(std::get_if<EncoderTpdo>(&m), encoder_, NodeRole::encoder) ||
         to_driver(std::get_if<DisplacementTpdo>(&m), displacement_, NodeRole::displacement));
}

bool Master::update_health(int64_t t_ns) noexcept {
  bool all = true;
  for (const NodeRole r : kNodeRoles) {
    if (!present_.has(r)) continue;
    NodeStatus& n = nodes_[index(r)];
    n.alive =
        n.last_heartbeat_ns != 0 && t_ns - n.last_heartbeat_ns <= heartbeat_timeout_ns_[index(r)];
    all = all && n.alive;
  }
  return all;
}

void Master::set_node_booted(NodeRole role, bool booted) noexcept {
  const auto bit = static_cast<uint8_t>(1u << index(role));
  if (booted || !present_.has(role)) {
    unbooted_mask_.fetch_and(static_cast<uint8_t>(~bit), std::memory_order_release);
  } else {
    unbooted_mask_.fetch_or(bit, std::memory_order_release);
  }
}

}  // namespace rigdrive::hal
