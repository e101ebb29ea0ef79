#include "rigdrive/daemon/sdo_service.hpp"

#include <time.h>

#include <cstdio>
#include <variant>

#include "rigdrive/hal/master/node_boot.hpp"

namespace rigdrive::daemon {

namespace {

SdoReply reply(SdoReplyKind kind, std::string message) {
  SdoReply r;
  r.kind = kind;
  r.message = std::move(message);
  return r;
}

void sleep_short() {
  timespec ts{0, 200'000};
  ::nanosleep(&ts, nullptr);
}

bool types_agree(const SdoValueType& eds, const SdoValueType& given) {
  // "hex" reads or writes the raw octets of any object; otherwise kind and width must match.
  if (given.kind == SdoValueKind::octets) return true;
  return eds.kind == given.kind && eds.bytes == given.bytes;
}

}  // namespace

RelayedTransfer run_relayed_transfer(RtLoop& loop, hal::SdoClientTransfer& t,
                                     const hal::CanFrame& first) {
  RelayedTransfer out;
  hal::SdoRelay& relay = loop.sdo_relay();
  if (!relay.acquire()) {
    out.busy = true;
    return out;
  }
  const uint32_t response_cob = hal::cob_sdo_tx(t.node());
  relay.drain();  // leftovers of an earlier transfer
  const uint64_t refused_before = relay.refused();
  std::optional<hal::CanFrame> next = first;
  while (true) {
    // A full ring is a lost request: the transfer's timeout sends it again (once).
    if (next) (void)relay.post(*next, response_cob);
    next.reset();
    if (t.finished()) break;
    if (relay.refused() != refused_before) {
      out.refused = true;
      break;
    }
    if (loop.finished()) {
      out.loop_stopped = true;
      break;
    }
    if (const auto f = relay.pop_response()) {
      next = t.on_frame(*f, hal::monotonic_now_ns());
      continue;
    }
    next = t.on_time(hal::monotonic_now_ns());
    if (!next) sleep_short();
  }
  relay.release();
  out.result = hal::SdoResult{t.status(), t.abort_code(), t.retries(), t.data()};
  return out;
}

std::optional<SdoValueType> sdo_value_type_of(hal::DataType t) noexcept {
  using DT = hal::DataType;
  using K = SdoValueKind;
  const std::string_view name = hal::to_string(t);
  switch (t) {
    case DT::real32:
      return SdoValueType{name, K::real, 4};
    case DT::real64:
      return SdoValueType{name, K::real, 8};
    case DT::visible_string:
      return SdoValueType{name, K::string, 0};
    case DT::octet_string:
    case DT::unicode_string:
    case DT::domain:
    case DT::time_of_day:
    case DT::time_difference:
      return SdoValueType{name, K::octets, 0};
    default:
      break;
  }
  const auto size = hal::size_of(t);
  if (!size || *size == 0 || *size > 8) return std::nullopt;
  return SdoValueType{name, hal::is_signed(t) ? K::signed_int : K::unsigned_int,
                      static_cast<uint8_t>(*size)};
}

struct SdoService::Prepared {
  Target target;
  uint16_t index = 0;
  uint8_t sub = 0;
  std::optional<SdoValueType> type;
  const char* type_from = "none";  // "eds", "type" (the request's), "none"
  std::vector<uint8_t> bytes;      // write
  std::string prefix;              // "drive (node 0x10): "
  std::string object;              // "0x6060sub0 (Modes of operation)"
};

std::optional<SdoReply> SdoService::refuse_if_controlling(const char* verb) const {
  if (loop_.finished()) return reply(SdoReplyKind::failed, "the RT loop is not running");
  const State s = loop_.snapshot().state;
  if (s == State::running || s == State::stopping) {
    return reply(SdoReplyKind::refused,
                 std::string(verb) + " refused while " + std::string(state_name(s)) +
                     ": SDO access is for commissioning, never while the loop controls the "
                     "drive (disarm first)");
  }
  return std::nullopt;
}

std::optional<SdoReply> SdoService::prepare(const nlohmann::json& params, bool write,
                                            Prepared& p) const {
  auto parsed = parse_sdo_params(params, write);
  if (auto* e = std::get_if<std::string>(&parsed)) return reply(SdoReplyKind::bad_params, *e);
  const SdoParams& sp = std::get<SdoParams>(parsed);
  bool found = false;
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const uint8_t id = hal::node_id(cfg_.ids, r);
    if (sp.node.role == hal::to_string(r) || sp.node.node_id == id) {
      p.target.role = r;
      p.target.id = id;
      const auto& eds = cfg_.eds[hal::index(r)];
      p.target.eds = eds ? &*eds : nullptr;
      found = true;
    }
  }
  if (!found) {
    return reply(SdoReplyKind::bad_params,
                 "node: " + hal::hex_text(static_cast<uint64_t>(sp.node.node_id), 2) +
                     " is not one of this rig's nodes (drive " + hal::hex_text(cfg_.ids.drive, 2) +
                     ", encoder " + hal::hex_text(cfg_.ids.encoder, 2) + ", displacement " +
                     hal::hex_text(cfg_.ids.displacement, 2) + ", displacement_y " +
                     hal::hex_text(cfg_.ids.displacement_y, 2) + ")");
  }
  p.index = sp.index;
  p.sub = sp.sub;
  p.prefix = std::string(hal::to_string(p.target.role)) + " (node " +
             hal::hex_text(p.target.id, 2) + "): ";
  p.object = hal::object_text(p.index, p.sub);
  if (p.target.eds) p.target.entry = p.target.eds->entry(p.index, p.sub);
  const auto eds_type =
      p.target.entry ? sdo_value_type_of(p.target.entry->data_type) : std::nullopt;
  if (p.target.entry && !p.target.entry->name.empty())
    p.object += " (" + p.target.entry->name + ")";
  if (eds_type && sp.type && !types_agree(*eds_type, *sp.type)) {
    return reply(SdoReplyKind::bad_params,
                 "type: " + p.object + " is " + std::string(eds_type->name) + " in the " +
                     std::string(hal::to_string(p.target.role)) + "'s EDS; '" +
                     std::string(sp.type->name) + "' does not match (leave type out, or hex)");
  }
  if (sp.type) {
    p.type = sp.type;
    p.type_from = "type";
  } else if (eds_type) {
    p.type = eds_type;
    p.type_from = "eds";
  }
  if (!write) return std::nullopt;
  if (!p.type) {
    return reply(SdoReplyKind::bad_params,
                 "type: " + p.object + " is not in the " +
                     std::string(hal::to_string(p.target.role)) +
                     (p.target.eds ? "'s EDS" : " EDS (none configured)") + ": give its type (" +
                     sdo_value_type_names() + ")");
  }
  auto bytes = encode_sdo_value(*p.type, sp.value);
  if (auto* e = std::get_if<std::string>(&bytes)) return reply(SdoReplyKind::bad_params, *e);
  p.bytes = std::move(std::get<std::vector<uint8_t>>(bytes));
  return std::nullopt;
}

SdoReply SdoService::finish(const Prepared& p, const char* verb, const RelayedTransfer& t) const {
  if (t.busy) {
    return reply(SdoReplyKind::refused,
                 p.prefix + verb + " " + p.object +
                     ": refused, a node's CANopen boot is using the SDO channel (status "
                     "\"canopen\" says which; try again when it is done)");
  }
  if (t.refused) {
    return reply(SdoReplyKind::refused, p.prefix + verb + " " + p.object +
                                            ": refused, the loop entered RUNNING during the "
                                            "transfer (SDO is never sent while it controls)");
  }
  if (t.loop_stopped) return reply(SdoReplyKind::failed, p.prefix + "the RT loop stopped");
  if (!t.result.ok()) {
    const bool timeout = t.result.abort_code == hal::sdo_abort::kTimeout &&
                         t.result.status == hal::SdoStatus::aborted_by_client;
    return reply(SdoReplyKind::failed, p.prefix + verb + " " + p.object + ": " +
                                           (timeout ? "no answer: " : "") + t.result.describe());
  }
  SdoReply r;
  const std::vector<uint8_t>& shown = std::string_view(verb) == "write" ? p.bytes : t.result.data;
  r.result = decode_sdo_value(p.type, shown);
  r.result["node"] = std::string(hal::to_string(p.target.role));
  r.result["node_id"] = p.target.id;
  r.result["index"] = p.index;
  r.result["sub"] = p.sub;
  r.result["object"] = p.object;
  r.result["type"] = p.type ? std::string(p.type->name) : "raw";
  r.result["type_from"] = p.type_from;
  r.result["retries"] = t.result.retries;
  r.result["operation"] = verb;
  return r;
}

SdoReply SdoService::read(const nlohmann::json& params) {
  Prepared p;
  if (auto r = prepare(params, false, p)) return *r;
  if (auto r = refuse_if_controlling("sdo_read")) return *r;
  hal::SdoClientTransfer::Options o;
  o.timeout_ns = cfg_.request_timeout_ns;
  o.max_upload_bytes = kSdoMaxValueBytes;
  hal::SdoClientTransfer t(p.target.id, o);
  const hal::CanFrame first = t.start_upload(p.index, p.sub, hal::monotonic_now_ns());
  return finish(p, "read", run_relayed_transfer(loop_, t, first));
}

SdoReply SdoService::write(const nlohmann::json& params) {
  Prepared p;
  if (auto r = prepare(params, true, p)) return *r;
  if (auto r = refuse_if_controlling("sdo_write")) return *r;
  hal::SdoClientTransfer::Options o;
  o.timeout_ns = cfg_.request_timeout_ns;
  hal::SdoClientTransfer t(p.target.id, o);
  const hal::CanFrame first = t.start_download(p.index, p.sub, p.bytes, hal::monotonic_now_ns());
  return finish(p, "write", run_relayed_transfer(loop_, t, first));
}

}  // namespace rigdrive::daemon
