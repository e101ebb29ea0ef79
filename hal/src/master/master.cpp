#include "rigdrive/hal/master/master.hpp"

#include <algorithm>
#include <variant>

#include "rigdrive/hal/codec/bus_budget.hpp"

namespace rigdrive::hal {

namespace {
int64_t monotonic_now(void*) {
  return monotonic_now_ns();
}

SignalTable table_for(const MasterParams& p) {
  return p.signals ? *p.signals : rigdrive_signal_table(p.ids, p.nodes.has(NodeRole::displacement));
}

// The torque unit on the string's side: the drive's (motor side) through the gearbox, or the
// map's own number where the target torque's scale is not the drive's.
scaling::TorqueScale string_side(const scaling::TorqueScale& motor, const SignalTable& t) {
  scaling::TorqueScale s = motor;
  s.rated_nm = motor.rated_nm * t.gear().string_per_motor_torque();
  return s;
}
}  // namespace

Master::Master(const MasterParams& p, CanBus& bus, MasterHooks hooks) noexcept
    : ids_(p.ids),
      present_(p.nodes),
      heartbeat_timeout_ns_(p.heartbeat_timeout_ns),
      master_hb_ns_(p.master_heartbeat_ns),
      bus_(bus),
      hooks_(hooks),
      table_(table_for(p)),
      drive_(table_, string_side(p.torque_scale, table_)),
      encoder_(table_),
      displacement_(table_) {
  if (hooks_.now_ns == nullptr) hooks_.now_ns = &monotonic_now;
  for (std::size_t i = 0; i < table_.rx_count(); ++i) {
    if (present_.has(table_.rx(i).node)) all_slots_ |= 1u << i;
  }
  for (auto& a : posted_scale_) a.store(0.0, std::memory_order_relaxed);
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
  drive_.set_torque_scale(string_side(s, table_));
}

void Master::post_device_scale(Signal s, double motor_side_scale) noexcept {
  posted_scale_[index(s)].store(motor_side_scale, std::memory_order_relaxed);
  posted_scale_mask_.fetch_or(1u << index(s), std::memory_order_release);
}

void Master::take_device_scales() noexcept {
  if (posted_scale_mask_.load(std::memory_order_relaxed) == 0) return;
  const uint32_t mask = posted_scale_mask_.exchange(0, std::memory_order_acq_rel);
  for (const Signal s : kSignals) {
    if ((mask >> index(s)) & 1u)
      table_.set_device_scale(s, posted_scale_[index(s)].load(std::memory_order_relaxed));
  }
}

void Master::send_sync(uint8_t counter, int64_t t_ns) noexcept {
  take_torque_unit();
  take_device_scales();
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
  return (fresh_slots_ & all_slots_) == all_slots_;
}

bool Master::read(int64_t until_ns, int64_t t_ns) noexcept {
  fresh_slots_ = 0;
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

void Master::count(DecodeError e) noexcept {
  hal::count(counters_, e);
}

void Master::on_pdo(int n, const CanFrame& f, int64_t now_ns) noexcept {
  const PdoSlot& slot = table_.rx(static_cast<std::size_t>(n));
  std::array<int64_t, kSignalCount> counts{};
  if (!table_.unpack(static_cast<std::size_t>(n), f, counts)) {
    count(DecodeError::wrong_dlc);
    return;
  }
  for (uint8_t i = 0; i < slot.count; ++i) {
    const Signal sig = slot.fields[i].signal;
    const int64_t c = counts[index(sig)];
    const bool in_range = sig == Signal::statusword
                              ? cia402::state_from_statusword(static_cast<uint16_t>(c)).has_value()
                              : (c <= table_.max_abs(sig) && c >= -table_.max_abs(sig));
    if (!in_range) {
      count(DecodeError::out_of_range);
      return;
    }
  }
  count(DecodeError::ok);
  // A sensor PDO received before this cycle's SYNC went out answers an earlier SYNC (it came too
  // late for its own cycle): taking it would feed the loop a sample one period old, for good if
  // the node keeps lagging. It is dropped and counted; the node counts as missing this cycle
  // unless its fresh answer arrives.
  if (f.rx_timestamp_ns != 0 && f.rx_timestamp_ns < sync_t_ns_) {
    ++stale_pdos_;
    return;
  }
  if (!present_.has(slot.node)) return;  // a role the rig does not have: not ours to take
  fresh_slots_ |= 1u << n;
  switch (slot.node) {
    case NodeRole::drive:
      drive_.on_pdo(slot, counts, fresh_slots_, now_ns);
      break;
    case NodeRole::encoder:
      encoder_.on_pdo(slot, counts, fresh_slots_, now_ns);
      break;
    case NodeRole::displacement:
    case NodeRole::displacement_y:  // the probes as two nodes: one driver, fresh once both are in
      displacement_.on_pdo(slot, counts, fresh_slots_, now_ns);
      break;
  }
  mark_operational(slot.node);
}

void Master::handle(const CanFrame& f, int64_t now_ns) noexcept {
  wire_bits_ += static_cast<uint64_t>(can_frame_bits(f.dlc));
  if (relay_.take(f)) return;  // an SDO answer for the non-RT client
  if ((f.flags & (kFrameExtended | kFrameRtr | kFrameError)) == 0 && f.id <= kStdIdMask) {
    const int n = table_.rx_slot(f.id);
    if (n != kNoSlot) {
      on_pdo(n, f, now_ns);
      return;
    }
  }
  // Everything else is a service frame (NMT, SYNC, heartbeat, EMCY) or not ours: a PDO the map
  // does not have (another layout, a PDO left on) is an unknown COB-ID.
  Message m;
  const DecodeError e = decode(f, ids_, m);
  const bool service =
      std::holds_alternative<HeartbeatMessage>(m) || std::holds_alternative<EmcyMessage>(m) ||
      std::holds_alternative<NmtMessage>(m) || std::holds_alternative<SyncMessage>(m);
  if (e != DecodeError::ok || !service) {
    count(e == DecodeError::ok ? DecodeError::unknown_cob_id : e);
    return;
  }
  count(DecodeError::ok);
  if (const auto* hb = std::get_if<HeartbeatMessage>(&m)) {
    on_heartbeat(*hb, now_ns);
    return;
  }
  if (const auto* em = std::get_if<EmcyMessage>(&m)) on_emcy(*em, now_ns);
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
