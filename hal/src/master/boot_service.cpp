#include "rigdrive/hal/master/boot_service.hpp"

#include <pthread.h>

#include <chrono>
#include <cstdio>

namespace rigdrive::hal {

namespace {
std::string node_text(const NodeBootConfig& c) {
  return std::string(to_string(c.role)) + " (node " + hex_text(c.node_id, 2) + "): ";
}
// A commissioning transfer holds the relay for at most a few of its own timeouts.
constexpr int64_t kLeaseWaitNs = 3'000'000'000;
}  // namespace

void BootService::record(NodeRole role, const BootResult& r, int64_t from_ns) {
  NodeBootState& s = state_[index(role)];
  s.attempted = true;
  s.booting = false;
  s.booted = r.ok;
  s.message = r.message;
  s.sdo_transfers = r.sdo_transfers;
  s.sdo_retries = r.sdo_retries;
  s.index = r.index;
  s.sub = r.sub;
  s.abort_code = r.abort_code;
  (r.ok ? s.boots : s.failures) += 1;
  s.busy_from_ns = from_ns;
  s.busy_until_ns = monotonic_now_ns();
  if (r.ok) s.device_scale = r.device_scale;
  if (r.ok && role == NodeRole::drive) drive_boot_ = r;
}

BootResult BootService::boot_on_bus(CanBus& bus, NodeRole role) {
  const int64_t from = monotonic_now_ns();
  BootResult r = boot_node(bus, cfg_[index(role)]);
  const std::lock_guard lock(mutex_);
  record(role, r, from);
  return r;
}

void BootService::start(LoopSide side) {
  stop();
  {
    const std::lock_guard lock(mutex_);
    side_ = std::move(side);
    stopping_ = false;
    for (const NodeRole r : kNodeRoles) side_.set_booted(r, state_[index(r)].booted);
  }
  thread_ = std::thread([this] {
    (void)pthread_setname_np(pthread_self(), "rd-boot");
    run();
  });
}

void BootService::stop() {
  if (!thread_.joinable()) return;
  {
    const std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

bool BootService::on_boot_up(NodeRole role, int64_t t_ns) {
  {
    const std::lock_guard lock(mutex_);
    const std::size_t i = index(role);
    const NodeBootState& s = state_[i];
    // Older than the node's latest boot, which began by resetting it: nothing new.
    if (t_ns < s.busy_from_ns) return false;
    // A boot-up inside the node's running or last boot: the first one answers the boot's own
    // reset communication; a second one means the node rebooted during its boot (its vendor
    // mapping is back), so it is booted again.
    const bool in_boot =
        s.booting ? t_ns >= s.busy_from_ns : (t_ns >= s.busy_from_ns && t_ns <= s.busy_until_ns);
    if (in_boot) {
      ++boot_ups_in_boot_[i];
      // While booting, run() sees the count when the boot ends; after it, queue here.
      if (s.booting || boot_ups_in_boot_[i] < 2) return false;
    }
    queued_[i] = true;
  }
  wake_.notify_all();
  return true;
}

void BootService::request_boot(NodeRole role) {
  {
    const std::lock_guard lock(mutex_);
    queued_[index(role)] = true;
  }
  wake_.notify_all();
}

NodeBootState BootService::state(NodeRole role) const {
  const std::lock_guard lock(mutex_);
  return state_[index(role)];
}

std::array<NodeBootState, kNodeRoleCount> BootService::states() const {
  const std::lock_guard lock(mutex_);
  return state_;
}

bool BootService::all_booted(NodeSet roles) const {
  const std::lock_guard lock(mutex_);
  for (const NodeRole r : kNodeRoles) {
    if (roles.has(r) && !state_[index(r)].booted) return false;
  }
  return true;
}

BootResult BootService::last_drive_boot() const {
  const std::lock_guard lock(mutex_);
  return drive_boot_;
}

int BootService::next_role(int64_t now_ns, int64_t* wait_ns, BootCause* cause) {
  for (const NodeRole r : kNodeRoles) {
    if (queued_[index(r)]) {
      queued_[index(r)] = false;
      *cause = state_[index(r)].attempted ? BootCause::boot_up : BootCause::first;
      return static_cast<int>(index(r));
    }
  }
  *wait_ns = -1;
  if (side_.retry_after_ns <= 0) return -1;
  for (const NodeRole r : kNodeRoles) {
    NodeBootState& s = state_[index(r)];
    if (s.booted || !s.attempted) continue;
    const int64_t due_in = s.busy_until_ns + side_.retry_after_ns - now_ns;
    if (due_in <= 0) {
      ++s.retries;
      *cause = BootCause::retry;
      return static_cast<int>(index(r));
    }
    if (*wait_ns < 0 || due_in < *wait_ns) *wait_ns = due_in;
  }
  return -1;
}

void BootService::run() {
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    int64_t wait_ns = -1;
    BootCause cause = BootCause::boot_up;
    const int n = next_role(monotonic_now_ns(), &wait_ns, &cause);
    if (n < 0) {
      if (wait_ns < 0) {
        wake_.wait(lock);
      } else {
        wake_.wait_for(lock, std::chrono::nanoseconds(wait_ns));
      }
      continue;
    }
    const NodeRole role = kNodeRoles[static_cast<std::size_t>(n)];
    state_[index(role)].booting = true;
    state_[index(role)].booted = false;  // as the master sees it from now on (no NMT start)
    state_[index(role)].busy_from_ns = monotonic_now_ns();
    boot_ups_in_boot_[index(role)] = 0;
    const int64_t from = state_[index(role)].busy_from_ns;
    lock.unlock();
    BootResult r = boot_through_relay(role);
    lock.lock();
    if (boot_ups_in_boot_[index(role)] > 1) {
      r.ok = false;
      r.message = node_text(cfg_[index(role)]) +
                  "rebooted during its boot (a second boot-up): booted again";
      queued_[index(role)] = true;
    }
    record(role, r, from);
    const NodeBootState s = state_[index(role)];
    const auto report = side_.on_result;
    lock.unlock();
    if (r.ok) side_.set_booted(role, true);
    if (report) report(role, cause, s);
    lock.lock();
  }
}

BootResult BootService::boot_through_relay(NodeRole role) {
  side_.set_booted(role, false);
  NodeBootConfig c = cfg_[index(role)];
  c.reset_communication = true;  // a known start whatever the node did since its boot-up
  c.sdo.timeout_ns += side_.relay_latency_ns;
  BootResult r;
  {
    SdoRelayBus bus(*side_.relay, c.node_id, monotonic_now_ns() + kLeaseWaitNs);
    if (!bus.leased()) {
      r.message = node_text(c) + "boot not started: a commissioning SDO transfer holds the channel";
      return r;
    }
    BootHooks hooks;
    // Before its NMT start: the drive's unit is the daemon's to accept, every read scale the
    // loop's to take.
    hooks.accept = [this, role](const BootResult& res) -> std::optional<std::string> {
      if (role == NodeRole::drive && side_.accept_drive) {
        if (auto refused = side_.accept_drive(res)) return refused;
      }
      if (side_.post_device_scale) {
        for (const Signal s : kSignals) {
          if (res.device_scale[index(s)] != 0.0)
            side_.post_device_scale(s, res.device_scale[index(s)]);
        }
      }
      return std::nullopt;
    };
    r = boot_node(bus, c, hooks);
    if (!r.ok && bus.refused()) {
      r.message = node_text(c) + "boot refused, the loop is RUNNING or STOPPING";
    }
  }
  return r;
}

}  // namespace rigdrive::hal
