#include "rigdrive/daemon/canopen_nodes.hpp"

#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/master/node_boot.hpp"

namespace rigdrive::daemon {

nlohmann::json canopen_status_json(const hal::BootService& boots, hal::NodeSet roles) {
  const auto states = boots.states();
  nlohmann::json j = nlohmann::json::object();
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (!roles.has(r)) continue;
    const NodeBootState& s = states[hal::index(r)];
    nlohmann::json n{{"booted", s.booted},     {"booting", s.booting}, {"boots", s.boots},
                     {"failures", s.failures}, {"retries", s.retries}, {"message", s.message},
                     {"abort_code", nullptr},  {"object", nullptr}};
    // The units its boot read from the device (signal map device units), SI per count.
    nlohmann::json units = nlohmann::json::object();
    for (const hal::Signal sig : hal::kSignals) {
      const double v = s.device_scale[hal::index(sig)];
      if (v != 0.0)
        units[std::string(hal::to_string(sig))] = {{"si_per_count", v},
                                                   {"unit", std::string(hal::si_unit(sig))}};
    }
    n["device_units"] = units;
    // The identity the boot checks, each value with where it comes from (config or EDS).
    const hal::NodeBootConfig& c = boots.config(r);
    const std::array<std::pair<const char*, const std::optional<uint32_t>*>, 4> ident{
        {{"device_type", &c.device_type},
         {"vendor_id", &c.vendor_id},
         {"product_code", &c.product_code},
         {"revision", &c.revision}}};
    nlohmann::json id = nlohmann::json::object();
    for (std::size_t i = 0; i < ident.size(); ++i) {
      const auto& [name, value] = ident[i];
      id[name] = value->has_value() ? nlohmann::json{{"expected", hal::hex_text(**value, 8)},
                                                     {"from", c.identity_from[i]}}
                                    : nlohmann::json(nullptr);
    }
    n["identity"] = id;
    if (s.index != 0) n["object"] = hal::object_text(s.index, s.sub);
    if (s.abort_code != 0) n["abort_code"] = hal::describe_sdo_abort(s.abort_code);
    j[std::string(hal::to_string(r))] = n;
  }
  return j;
}

hal::BootService::LoopSide loop_side(
    RtLoop& loop, int64_t retry_after_ns,
    std::function<void(hal::NodeRole, hal::BootCause, const NodeBootState&)> on_result) {
  hal::BootService::LoopSide side;
  side.relay = &loop.sdo_relay();
  side.set_booted = [&loop](hal::NodeRole r, bool booted) { loop.set_node_booted(r, booted); };
  side.post_device_scale = [&loop](hal::Signal s, double scale) {
    loop.post_device_scale(s, scale);
  };
  side.relay_latency_ns = 2 * loop.period_ns();
  side.retry_after_ns = retry_after_ns;
  side.on_result = std::move(on_result);
  return side;
}

bool forward_boot_up(hal::BootService& boots, const LoopEvent& e) {
  if (e.kind != LoopEventKind::boot_up || e.a >= static_cast<uint32_t>(kNodeCount)) return false;
  return boots.on_boot_up(static_cast<hal::NodeRole>(e.a), e.t_ns);
}

}  // namespace rigdrive::daemon
