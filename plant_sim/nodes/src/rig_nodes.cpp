#include "rigdrive/plant/nodes/rig_nodes.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <variant>

namespace rigdrive::plant::nodes {

namespace hal = rigdrive::hal;
namespace cia402 = rigdrive::hal::cia402;
namespace scaling = rigdrive::hal::scaling;

PlantSample sample_from_state(double rho_m, double theta_rad, double phi_rad, double alpha_rad,
                              double theta_dot_rad_s, double alpha_dot_rad_s) noexcept {
  // The rotor centre sits at radius rho in direction theta + phi (paper Fig. 3, eq. 2).
  const double whirl = theta_rad + phi_rad;
  return PlantSample{theta_rad,       theta_dot_rad_s,         alpha_rad,
                     alpha_dot_rad_s, rho_m * std::cos(whirl), rho_m * std::sin(whirl)};
}

int32_t quantise_angle_counts(double rad, int64_t counts_per_rev) noexcept {
  const double step_rad = 2.0 * std::numbers::pi / static_cast<double>(counts_per_rev);
  return scaling::rad_to_counts(std::nearbyint(rad / step_rad) * step_rad);
}

int32_t quantise_rate_counts(double rad_per_s, int64_t counts_per_rev) noexcept {
  const int64_t step = scaling::kCountsPerRev / counts_per_rev;  // protocol counts per sensor count
  const double sensor =
      std::nearbyint(rad_per_s / (scaling::kRadPerCount * static_cast<double>(step)));
  const double limit = static_cast<double>(scaling::kMaxVelocityCountsPerS / step);
  return static_cast<int32_t>(std::clamp(std::isnan(sensor) ? 0.0 : sensor, -limit, limit) *
                              static_cast<double>(step));
}

int32_t quantise_displacement_nm(double m, double resolution_m) noexcept {
  return scaling::metres_to_nm(std::nearbyint(m / resolution_m) * resolution_m);
}

hal::CanFrame encode_shaft_state(int32_t alpha_counts, int32_t alpha_dot_counts_per_s,
                                 uint32_t id) noexcept {
  hal::CanFrame f;
  f.id = id;
  f.dlc = 8;
  for (int i = 0; i < 4; ++i) {
    f.data[i] = static_cast<uint8_t>(static_cast<uint32_t>(alpha_counts) >> (8 * i));
    f.data[4 + i] = static_cast<uint8_t>(static_cast<uint32_t>(alpha_dot_counts_per_s) >> (8 * i));
  }
  return f;
}

std::optional<ShaftTorque> decode_shaft_torque(const hal::CanFrame& f) noexcept {
  if (f.id != kShaftTorqueId || f.flags != 0 || f.dlc != 5) return std::nullopt;
  uint32_t raw = 0;
  for (int i = 0; i < 4; ++i) raw |= static_cast<uint32_t>(f.data[i]) << (8 * i);
  return ShaftTorque{static_cast<double>(static_cast<int32_t>(raw)) * 1e-6, (f.data[4] & 1) != 0};
}

std::string_view validate(const RigNodesConfig& c) noexcept {
  if (!hal::valid(c.ids)) return "node ids must be distinct and in 1..127";
  if (c.nodes.has(NodeKind::displacement_y)) {
    const uint8_t y = c.ids.displacement_y;
    if (y < 1 || y > 127 || y == c.ids.master || y == c.ids.drive || y == c.ids.encoder ||
        y == c.ids.displacement)
      return "displacement_y_node must be in 1..127 and differ from the other nodes' ids";
  }
  const int64_t cpr = c.sensors.encoder_counts_per_rev;
  if (cpr < 1 || cpr > scaling::kCountsPerRev || scaling::kCountsPerRev % cpr != 0) {
    return "encoder_counts_per_rev must be a power of two in 1..1048576";
  }
  const double res = c.sensors.displacement_resolution_m;
  if (!std::isfinite(res) || res < 1e-9 || res > 1e-3) {
    return "displacement_resolution_m must be in 1e-9..1e-3 m";
  }
  for (double n :
       {c.sensors.angle_noise_rad, c.sensors.rate_noise_rad_s, c.sensors.displacement_noise_m}) {
    if (!std::isfinite(n) || n < 0) return "sensor noise must be finite and >= 0";
  }
  if (c.sensors.delay_periods < 0 || c.sensors.delay_periods > kMaxDelayPeriods) {
    return "delay_periods must be in 0..64";
  }
  if (c.heartbeat_period_ns < 0 || c.rpdo_timeout_ns < 0 || c.master_heartbeat_timeout_ns < 0) {
    return "heartbeat / timeout periods must be >= 0";
  }
  return {};
}

RigNodes::RigNodes(const RigNodesConfig& config, hal::CanBus& bus)
    : cfg_(config),
      bus_(bus),
      codec_(config.ids),
      nmt_{hal::NmtNode(config.ids.drive), hal::NmtNode(config.ids.encoder),
           hal::NmtNode(config.ids.displacement), hal::NmtNode(config.ids.displacement_y)},
      drive_(cia402::Drive::Config{config.rpdo_timeout_ns, scaling::kMaxTorquePermille}),
      rng_(config.seed) {
  if (cfg_.eds) {
    for (const NodeKind k : kNodeKinds) {
      if (!cfg_.nodes.has(k)) continue;  // no dictionary for a node the rig does not have
      hal::Eds e = (*cfg_.eds)[index(k)];
      e.node_id = hal::node_id(cfg_.ids, k);
      // $NODEID was expanded with the id the EDS was parsed for; the dictionary serves this id.
      od_[index(k)].emplace(e);
      sdo_[index(k)].emplace(hal::node_id(cfg_.ids, k), *od_[index(k)]);
    }
    refresh_scales();
  }
}

void RigNodes::refresh_scales() noexcept {
  for (const hal::Signal s : hal::kSignals) {
    const hal::SignalSpec& sp = cfg_.signals[s];
    double scale = sp.scale;
    // A pointer, not a conditional copy of the dictionary (that would allocate on every SDO).
    const hal::ObjectDictionary* od =
        sp.mapped && od_[index(sp.node)] ? &*od_[index(sp.node)] : nullptr;
    if (sp.device_unit != hal::DeviceUnit::none && od != nullptr) {
      // The unit objects read by value, no allocation.
      const hal::UnitObjects u = hal::unit_objects(sp);
      std::array<uint64_t, 2> v{};
      bool ok = true;
      for (std::size_t i = 0; i < u.count; ++i) {
        const auto got = od->get_unsigned(u.objects[i].index, u.objects[i].sub);
        ok = ok && got.has_value();
        v[i] = got.value_or(0);
      }
      // The device's own unit, as the master's boot computes it; a bad one leaves the config's.
      const hal::UnitScale us = hal::scale_from_unit_values(sp.device_unit, v);
      if (ok && us.problem == hal::UnitProblem::none) scale = us.scale;
    }
    device_scale_[index(s)] = hal::string_side_scale(s, scale, cfg_.gear);
  }
}

void RigNodes::put(hal::Signal s, double si) noexcept {
  const hal::SignalSpec& sp = cfg_.signals[s];
  if (!sp.mapped || !od_[index(sp.node)]) return;
  const double count = std::nearbyint((si - sp.offset) / (sp.sign * device_scale_[index(s)]));
  const auto bits = hal::size_of(sp.type).value_or(4) * 8;
  uint64_t raw = 0;
  const bool angle = s == hal::Signal::drive_position || s == hal::Signal::stator_angle;
  if (angle) {
    // A position counts forever and wraps on its width, as a real encoder's does.
    const double m = std::fmod(count, 18446744073709551616.0);
    raw = static_cast<uint64_t>(static_cast<int64_t>(m));
  } else {
    const bool sgn = hal::is_signed(sp.type);
    const double hi = sgn ? std::ldexp(1.0, static_cast<int>(bits) - 1) - 1.0
                          : std::ldexp(1.0, static_cast<int>(bits)) - 1.0;
    const double lo = sgn ? -hi - 1.0 : 0.0;
    raw = static_cast<uint64_t>(static_cast<int64_t>(std::clamp(count, lo, hi)));
  }
  if (bits < 64) raw &= (uint64_t{1} << bits) - 1;
  (void)od_[index(sp.node)]->set(sp.index, sp.sub, raw);
}

int64_t RigNodes::heartbeat_period_ns(NodeKind k) const noexcept {
  if (!od_[index(k)]) return cfg_.heartbeat_period_ns;
  return static_cast<int64_t>(od_[index(k)]->get_unsigned(0x1017, 0).value_or(0)) * 1'000'000;
}

bool RigNodes::drive_in_cst() const noexcept {
  const auto& od = od_[index(NodeKind::drive)];
  return !od || od->get_signed(hal::obj::kModesOfOperation, 0).value_or(0) == hal::obj::kModeCst;
}

void RigNodes::send(const hal::CanFrame& f, NodeKind from) noexcept {
  (void)from;
  if (faults_.drop_fraction > 0.0 && uniform_(rng_) < faults_.drop_fraction) {
    ++stats_.frames_dropped_by_fault;
    return;
  }
  if (bus_.send(f) != hal::SendResult::ok) ++stats_.send_failures;
}

void RigNodes::send_emcy(NodeKind from, uint16_t code) noexcept {
  hal::EmcyMessage m;
  m.node = nmt(from).id();
  m.error_code = code;
  // Error register 0x1001: bit 0 generic, bit 4 communication (CiA 301).
  m.error_register = code == cia402::kEmcyErrorReset ? 0x00
                     : (code & 0xF000) == 0x8000     ? 0x11
                                                     : 0x01;
  send(hal::encode(m), from);
  ++stats_.emcy_sent;
}

void RigNodes::power_on(int64_t now_ns) noexcept {
  for (const NodeKind k : kNodeKinds) {
    if (!emulated(k)) continue;
    nmt_[index(k)].boot();
    send(hal::encode(hal::HeartbeatMessage{nmt(k).id(), hal::NmtState::boot_up}), k);
    next_heartbeat_ns_[index(k)] = now_ns + heartbeat_period_ns(k);
  }
  drive_.power_on();
}

RigNodes::Event RigNodes::on_frame(const hal::CanFrame& frame, int64_t now_ns) noexcept {
  if (canopen()) {
    for (const NodeKind k : kNodeKinds) {
      if (frame.id != hal::cob_sdo_rx(nmt(k).id())) continue;
      if (!emulated(k)) return Event::none;  // the external drive answers its own SDO
      // SDO is served in pre-operational and operational (CiA 301 table 81), not in stopped.
      if (!nmt(k).booted() || nmt(k).state() == hal::NmtState::stopped) return Event::none;
      ++stats_.sdo_requests;
      serve_sdo(k, frame, now_ns);
      refresh_scales();  // a write may have changed a unit (0x6001, 0x6131, ...)
      if (k == NodeKind::drive) {
        auto& od = *od_[index(k)];
        od.set(hal::obj::kModesOfOperationDisplay, 0,
               od.get_unsigned(hal::obj::kModesOfOperation, 0).value_or(0));
      }
      return Event::sdo;
    }
    const auto& od = *od_[index(NodeKind::drive)];
    const hal::PdoConfig rp = od.rpdo(1);
    if (!emulated(NodeKind::drive) && rp.present && rp.valid && frame.id == rp.cob_id) {
      return Event::none;  // the external drive's RPDO
    }
    if (rp.present && rp.valid && frame.id == rp.cob_id && frame.flags == 0) {
      if (!nmt(NodeKind::drive).pdo_allowed()) return Event::none;
      if (!od_[index(NodeKind::drive)]->unpack(rp, frame)) {
        ++stats_.rejected_frames;
        return Event::rejected;
      }
      const hal::SignalSpec& cws = cfg_.signals[hal::Signal::controlword];
      const hal::SignalSpec& tqs = cfg_.signals[hal::Signal::target_torque];
      const auto cw = static_cast<uint16_t>(od.get_unsigned(cws.index, cws.sub).value_or(0));
      const auto tq = static_cast<int16_t>(std::clamp<int64_t>(
          tqs.sign * od.get_signed(tqs.index, tqs.sub).value_or(0), -32767, 32767));
      drive_.on_rpdo(cw, drive_in_cst() ? tq : int16_t{0}, now_ns);
      last_rpdo_ns_ = now_ns;
      ++stats_.rpdos;
      return Event::rpdo;
    }
    if (frame.id == hal::cob_rpdo1(cfg_.ids.drive)) return Event::none;  // not mapped: ignored
  }
  hal::Message msg;
  if (codec_.decode(frame, msg) != hal::DecodeError::ok) {
    ++stats_.rejected_frames;
    return Event::rejected;
  }
  if (const auto* nmt = std::get_if<hal::NmtMessage>(&msg)) {
    bool any = false;
    for (const NodeKind k : kNodeKinds) {
      if (!emulated(k)) continue;
      const auto e = nmt_[index(k)].on_command(nmt->command, nmt->target);
      any = any || e.applies;
      if (e.send_boot_up) {
        if (od_[index(k)]) {
          if (nmt->command == hal::NmtCommand::reset_node) {
            od_[index(k)]->reset_all();
          } else {
            od_[index(k)]->reset_communication();
          }
          sdo_[index(k)]->reset();
          late_[index(k)].count = 0;
          apply_identity_fault(k);
          refresh_scales();
          next_heartbeat_ns_[index(k)] = now_ns + heartbeat_period_ns(k);
        }
        if (k == NodeKind::drive) {
          drive_ = cia402::Drive(
              cia402::Drive::Config{cfg_.rpdo_timeout_ns, scaling::kMaxTorquePermille});
          drive_.power_on();
        }
        send(hal::encode(hal::HeartbeatMessage{this->nmt(k).id(), hal::NmtState::boot_up}), k);
      }
    }
    if (any) ++stats_.nmt_commands;
    return Event::nmt;
  }
  if (const auto* sy = std::get_if<hal::SyncMessage>(&msg)) {
    ++stats_.syncs;
    last_sync_counter_ = sy->counter;
    return Event::sync;
  }
  if (const auto* r = std::get_if<hal::DriveRpdo>(&msg)) {
    if (!emulated(NodeKind::drive)) return Event::none;
    if (!nmt(NodeKind::drive).pdo_allowed()) return Event::none;  // PDOs only in operational
    drive_.on_rpdo(r->controlword, r->target_torque_permille, now_ns);
    last_rpdo_ns_ = now_ns;
    ++stats_.rpdos;
    return Event::rpdo;
  }
  if (const auto* hb = std::get_if<hal::HeartbeatMessage>(&msg)) {
    if (hb->node == cfg_.ids.master) {
      last_master_heartbeat_ns_ = now_ns;
      master_heartbeat_lost_ = false;
    }
  }
  return Event::none;
}

double RigNodes::noise(NodeKind k, double base_std, int64_t now_ns) noexcept {
  double s = base_std;
  if (now_ns < faults_.noise_burst_until_ns[index(k)]) {
    s = std::hypot(s, faults_.noise_burst_std[index(k)]);
  }
  return s > 0.0 ? s * normal_(rng_) : 0.0;
}

hal::EncoderTpdo RigNodes::measure_encoder(const PlantSample& s, int64_t now_ns) noexcept {
  const auto& c = cfg_.sensors;
  return hal::EncoderTpdo{
      quantise_angle_counts(s.theta_rad + noise(NodeKind::encoder, c.angle_noise_rad, now_ns),
                            c.encoder_counts_per_rev),
      quantise_rate_counts(
          s.theta_dot_rad_s + (c.rate_noise_rad_s > 0 ? c.rate_noise_rad_s * normal_(rng_) : 0.0),
          c.encoder_counts_per_rev)};
}

hal::DisplacementTpdo RigNodes::measure_displacement(const PlantSample& s,
                                                     int64_t now_ns) noexcept {
  const auto& c = cfg_.sensors;
  const double nx = noise(NodeKind::displacement, c.displacement_noise_m, now_ns);
  const double ny = noise(NodeKind::displacement, c.displacement_noise_m, now_ns);
  return hal::DisplacementTpdo{quantise_displacement_nm(s.x_m + nx, c.displacement_resolution_m),
                               quantise_displacement_nm(s.y_m + ny, c.displacement_resolution_m)};
}

void RigNodes::measure_drive(const PlantSample& s, int64_t now_ns) noexcept {
  const auto& c = cfg_.sensors;
  last_tpdo1_.position_counts = quantise_angle_counts(
      s.alpha_rad + noise(NodeKind::drive, c.angle_noise_rad, now_ns), c.encoder_counts_per_rev);
  last_tpdo2_.velocity_counts_per_s = quantise_rate_counts(
      s.alpha_dot_rad_s + (c.rate_noise_rad_s > 0 ? c.rate_noise_rad_s * normal_(rng_) : 0.0),
      c.encoder_counts_per_rev);
}

void RigNodes::answer_sync(const PlantSample& truth, int64_t now_ns) noexcept {
  // Measurement delay: keep the last delay_periods + 1 samples.
  const int cap = kMaxDelayPeriods + 1;
  history_head_ = (history_head_ + 1) % cap;
  history_[history_head_] = truth;
  history_count_ = std::min(history_count_ + 1, cap);
  const int age = std::min(cfg_.sensors.delay_periods, history_count_ - 1);
  const PlantSample& s = history_[(history_head_ - age + cap) % cap];

  if (canopen()) {
    answer_sync_canopen(s, now_ns);
    return;
  }
  if (nmt(NodeKind::drive).pdo_allowed()) {
    if (!faults_.frozen[0]) measure_drive(s, now_ns);
    last_tpdo1_.statusword = drive_.statusword();
    last_tpdo2_.torque_permille = drive_.torque_permille();
    send(hal::encode(last_tpdo1_, cfg_.ids), NodeKind::drive);
    send(hal::encode(last_tpdo2_, cfg_.ids), NodeKind::drive);
    stats_.tpdos_sent += 2;
  }
  if (emulated(NodeKind::encoder) && nmt(NodeKind::encoder).pdo_allowed()) {
    if (!faults_.frozen[1]) last_enc_ = measure_encoder(s, now_ns);
    send(hal::encode(last_enc_, cfg_.ids), NodeKind::encoder);
    ++stats_.tpdos_sent;
  }
  if (nmt(NodeKind::displacement).pdo_allowed()) {
    if (!faults_.frozen[2]) last_disp_ = measure_displacement(s, now_ns);
    send(hal::encode(last_disp_, cfg_.ids), NodeKind::displacement);
    ++stats_.tpdos_sent;
  }
}

void RigNodes::answer_sync_canopen(const PlantSample& s, int64_t now_ns) noexcept {
  // The measured quantities (quantised to the sensor, noise, faults as in the fixed layout), each
  // written to its object in its node's unit by the signal map.
  using hal::Signal;
  if (emulated(NodeKind::drive) && nmt(NodeKind::drive).pdo_allowed()) {
    if (!faults_.frozen[0]) measure_drive(s, now_ns);
    auto& od = *od_[index(NodeKind::drive)];
    const hal::SignalSpec& sw = cfg_.signals[Signal::statusword];
    od.set(sw.index, sw.sub, drive_.statusword());
    put(Signal::drive_position, scaling::counts_to_rad(last_tpdo1_.position_counts));
    put(Signal::drive_velocity, scaling::counts_per_s_to_radps(last_tpdo2_.velocity_counts_per_s));
    // The drive reports its torque in its own unit: the count it applies.
    const hal::SignalSpec& ta = cfg_.signals[Signal::torque_actual];
    const int16_t tq = drive_in_cst() ? drive_.torque_permille() : int16_t{0};
    od.set(ta.index, ta.sub, static_cast<uint16_t>(static_cast<int16_t>(ta.sign * tq)));
  }
  if (emulated(NodeKind::encoder) && nmt(NodeKind::encoder).pdo_allowed()) {
    if (!faults_.frozen[1]) last_enc_ = measure_encoder(s, now_ns);
    put(Signal::stator_angle, scaling::counts_to_rad(last_enc_.position_counts));
    put(Signal::stator_rate, scaling::counts_per_s_to_radps(last_enc_.velocity_counts_per_s));
  }
  // One measurement of both axes, whether the probes are one node or two (displacement_y).
  const auto sending = [&](NodeKind k) { return emulated(k) && nmt(k).pdo_allowed(); };
  if (sending(NodeKind::displacement) || sending(NodeKind::displacement_y)) {
    if (!faults_.frozen[2]) last_disp_ = measure_displacement(s, now_ns);
    put(Signal::rotor_x, scaling::nm_to_metres(last_disp_.x_nm));
    put(Signal::rotor_y, scaling::nm_to_metres(last_disp_.y_nm));
  }
  for (const NodeKind k : kNodeKinds) {
    if (!emulated(k) || !nmt(k).pdo_allowed()) continue;
    const auto& od = *od_[index(k)];
    for (uint8_t n = 1; n <= 4; ++n) {
      const hal::PdoConfig p = od.tpdo(n);
      if (!p.present) break;
      // Synchronous cyclic types 1..240: every n-th SYNC (CiA 301 §7.2.2.2).
      if (!p.valid || p.transmission_type < 1 || p.transmission_type > 240) continue;
      if (stats_.syncs % p.transmission_type != 0) continue;
      hal::CanFrame f;
      if (od.pack(p, f)) {
        send(f, k);
        ++stats_.tpdos_sent;
      }
    }
  }
}

void RigNodes::reboot(NodeKind k, int64_t now_ns) noexcept {
  (void)on_frame(hal::encode(hal::NmtMessage{hal::NmtCommand::reset_node, nmt(k).id()}), now_ns);
}

void RigNodes::serve_sdo(NodeKind k, const hal::CanFrame& request, int64_t now_ns) noexcept {
  const SdoFault& f = faults_.sdo[index(k)];
  if (f.mode == SdoFault::Mode::silent) return;
  std::optional<hal::CanFrame> answer;
  // Initiate requests carry the object (bytes 1..3); segments do not and are served as usual.
  const uint8_t ccs = request.data[0] >> 5;
  const bool initiate = ccs == 1 || ccs == 2;
  const uint16_t object = static_cast<uint16_t>(request.data[1] | (request.data[2] << 8));
  if (f.abort_index != 0 && initiate && request.dlc == 8 && object == f.abort_index) {
    hal::CanFrame a;
    a.id = hal::cob_sdo_tx(nmt(k).id());
    a.dlc = 8;
    a.data[0] = 0x80;  // abort transfer (CiA 301 7.2.4.3.17)
    a.data[1] = request.data[1];
    a.data[2] = request.data[2];
    a.data[3] = request.data[3];
    for (int i = 0; i < 4; ++i) a.data[4 + i] = static_cast<uint8_t>(f.abort_code >> (8 * i));
    sdo_[index(k)]->reset();
    answer = a;
  } else {
    answer = sdo_[index(k)]->on_frame(request);
  }
  if (!answer) return;
  if (f.mode == SdoFault::Mode::late) {
    LateAnswers& q = late_[index(k)];
    if (q.count < LateAnswers::kCapacity) {
      q.frame[q.count] = *answer;
      q.due_ns[q.count] = now_ns + f.late_ns;
      ++q.count;
    }
    return;
  }
  send(*answer, k);
}

void RigNodes::apply_identity_fault(NodeKind k) noexcept {
  const uint32_t code = faults_.sdo[index(k)].product_code;
  if (code != 0 && od_[index(k)]) (void)od_[index(k)]->set(0x1018, 2, code);
}

void RigNodes::set_sdo_fault(NodeKind k, const SdoFault& f) noexcept {
  faults_.sdo[index(k)] = f;
  if (f.mode != SdoFault::Mode::late) late_[index(k)].count = 0;
  apply_identity_fault(k);
}

void RigNodes::fault_drive(uint16_t emcy_code) noexcept {
  drive_.raise_fault(emcy_code);
}

void RigNodes::poll(int64_t now_ns) noexcept {
  // A drive whose NMT state left operational gets no more RPDOs: its watchdog then faults it.
  drive_.tick(now_ns);
  if (cfg_.master_heartbeat_timeout_ns > 0 && last_master_heartbeat_ns_ >= 0 &&
      !master_heartbeat_lost_ &&
      now_ns - last_master_heartbeat_ns_ > cfg_.master_heartbeat_timeout_ns) {
    master_heartbeat_lost_ = true;  // heartbeat consumer: master gone
    drive_.raise_fault(cia402::kEmcyHeartbeat);
  }
  if (auto e = drive_.take_emcy()) {
    if (nmt(NodeKind::drive).emcy_allowed()) send_emcy(NodeKind::drive, *e);
  }
  for (const NodeKind k : kNodeKinds) {
    LateAnswers& q = late_[index(k)];
    int sent = 0;
    while (sent < q.count && now_ns >= q.due_ns[sent]) send(q.frame[sent++], k);
    for (int i = sent; i < q.count; ++i) {
      q.frame[i - sent] = q.frame[i];
      q.due_ns[i - sent] = q.due_ns[i];
    }
    q.count -= sent;
  }
  for (const NodeKind k : kNodeKinds) {
    const int64_t period = heartbeat_period_ns(k);
    if (period <= 0 || !emulated(k)) continue;
    int64_t& next_ns = next_heartbeat_ns_[index(k)];
    if (now_ns < next_ns) continue;
    if (!faults_.heartbeat_stopped[index(k)] && nmt(k).heartbeat_allowed()) {
      send(hal::encode(hal::HeartbeatMessage{nmt(k).id(), nmt(k).state()}), k);
    }
    next_ns += period;
    if (next_ns <= now_ns) next_ns = now_ns + period;
  }
}

int64_t RigNodes::next_poll_ns() const noexcept {
  int64_t t = INT64_MAX;
  for (const NodeKind k : kNodeKinds) {
    if (emulated(k) && heartbeat_period_ns(k) > 0) t = std::min(t, next_heartbeat_ns_[index(k)]);
    if (late_[index(k)].count > 0) t = std::min(t, late_[index(k)].due_ns[0]);
  }
  if (cfg_.rpdo_timeout_ns > 0 && drive_.state() == cia402::State::operation_enabled) {
    t = std::min(t, last_rpdo_ns_ + cfg_.rpdo_timeout_ns + 1);
  }
  if (drive_.state() == cia402::State::fault_reaction_active) t = 0;  // finish it now
  if (cfg_.master_heartbeat_timeout_ns > 0 && last_master_heartbeat_ns_ >= 0 &&
      !master_heartbeat_lost_) {
    t = std::min(t, last_master_heartbeat_ns_ + cfg_.master_heartbeat_timeout_ns + 1);
  }
  return t;
}

bool RigNodes::drive_enabled() const noexcept {
  if (cfg_.external_drive) return external_torque_.enabled;
  return drive_.state() == cia402::State::operation_enabled;
}

double RigNodes::applied_torque_nm() const noexcept {
  if (cfg_.external_drive) return external_torque_.torque_nm;
  if (!nmt(NodeKind::drive).pdo_allowed()) return 0.0;
  if (const auto& od = od_[index(NodeKind::drive)]) {
    if (!drive_in_cst()) return 0.0;
    // Per-mille of the rated torque 0x6076 (mN*m).
    const double rated_nm =
        static_cast<double>(od->get_unsigned(hal::obj::kRatedTorque, 0).value_or(0)) * 1e-3;
    return static_cast<double>(drive_.torque_permille()) * rated_nm / 1000.0 *
           cfg_.gear.string_per_motor_torque();
  }
  return scaling::permille_to_torque_nm(drive_.torque_permille());
}

std::optional<std::string> rate_drive(hal::Eds& drive, double rated_torque_nm) {
  const double mnm = std::round(rated_torque_nm * 1e3);
  if (!std::isfinite(rated_torque_nm) || mnm < 1.0 || mnm > 4294967295.0) {
    return "drive rated torque " + std::to_string(rated_torque_nm) +
           " N m is out of range (0.001 .. 4.29e6 N m, 0x6076 holds mN m as UNSIGNED32)";
  }
  const auto it = drive.entries.find({hal::obj::kRatedTorque, 0});
  if (it == drive.entries.end()) return drive.file + ": no 0x6076sub0 (motor rated torque)";
  const auto v = static_cast<uint32_t>(mnm);
  it->second.value = {static_cast<uint8_t>(v), static_cast<uint8_t>(v >> 8),
                      static_cast<uint8_t>(v >> 16), static_cast<uint8_t>(v >> 24)};
  return std::nullopt;
}

}  // namespace rigdrive::plant::nodes
