// Status socket request parser (daemon/status/src/status_protocol.cpp): any line gives a request
// or a protocol error with a message, never an exception; the reply to it is exactly one line of
// valid JSON that echoes the id; subscribe's rate is within the limits or refused with a reason;
// sdo_read/sdo_write params parse or are refused with a message, and a parsed value encodes to
// its type's width (or is refused with a reason) and decodes back to one reply object.
#include <nlohmann/json.hpp>
#include <string>

#include "fuzz_check.hpp"
#include "rigdrive/daemon/sdo_params.hpp"
#include "rigdrive/daemon/status_protocol.hpp"

using namespace rigdrive::daemon;
using nlohmann::json;

namespace {
void check_line(const std::string& line, const json& id) {
  FUZZ_CHECK(!line.empty() && line.back() == '\n', "reply does not end in a newline");
  FUZZ_CHECK(line.find('\n') == line.size() - 1, "reply spans several lines");
  const json back = json::parse(line, nullptr, false);
  FUZZ_CHECK(!back.is_discarded() && back.is_object(), "reply is not a JSON object: %s",
             line.c_str());
  FUZZ_CHECK(back.contains("id") && back["id"] == id, "reply does not echo the id: %s",
             line.c_str());
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  ProtocolError err;
  const auto req = parse_request(text, &err);
  if (!req) {
    FUZZ_CHECK(!err.message.empty(), "rejected without a message");
    FUZZ_CHECK(err.code < 0, "error code %d", err.code);
    FUZZ_CHECK(err.id.is_null() || err.id.is_number() || err.id.is_string(), "bad error id");
    check_line(error_line(err.id, err.code, err.message), err.id);
    return 0;
  }
  FUZZ_CHECK(req->params.is_object(), "params is not an object");
  FUZZ_CHECK(req->id.is_null() || req->id.is_number() || req->id.is_string(), "bad id type");
  // The server's replies to it: unknown method (names it), result with the params echoed.
  check_line(
      error_line(req->id, status_error::kMethodNotFound, "unknown method '" + req->method + "'"),
      req->id);
  check_line(result_line(req->id, req->params), req->id);
  (void)is_control_method(req->method);
  const RateLimits limits;
  std::string why;
  const auto hz = parse_subscribe_rate(req->params, limits, &why);
  if (hz) {
    FUZZ_CHECK(*hz >= limits.min_hz && *hz <= limits.max_hz, "rate %g outside the limits", *hz);
  } else {
    FUZZ_CHECK(!why.empty(), "rate refused without a reason");
  }
  (void)notification_line(req->method, req->params);
  for (const bool write : {false, true}) {
    const auto sdo = parse_sdo_params(req->params, write);
    if (const auto* e = std::get_if<std::string>(&sdo)) {
      FUZZ_CHECK(!e->empty(), "sdo params refused without a message");
      continue;
    }
    const SdoParams& p = std::get<SdoParams>(sdo);
    FUZZ_CHECK(p.node.role.empty() == (p.node.node_id != 0), "node neither role nor id");
    FUZZ_CHECK(p.node.node_id >= 0 && p.node.node_id <= 127, "node id %d", p.node.node_id);
    if (!write) continue;
    for (const SdoValueType& t : kSdoValueTypes) {
      const auto bytes = encode_sdo_value(p.type.value_or(t), p.value);
      if (const auto* b = std::get_if<std::vector<uint8_t>>(&bytes)) {
        const SdoValueType& used = p.type.value_or(t);
        FUZZ_CHECK(used.bytes == 0 || b->size() == used.bytes, "value of %zu bytes for %s",
                   b->size(), std::string(used.name).c_str());
        FUZZ_CHECK(!b->empty() && b->size() <= kSdoMaxValueBytes, "value of %zu bytes", b->size());
        const json back = decode_sdo_value(used, *b);
        FUZZ_CHECK(back.is_object() && back.contains("hex"), "decoded value has no hex");
      } else {
        FUZZ_CHECK(!std::get<std::string>(bytes).empty(), "value refused without a reason");
      }
    }
  }
  // /proc/<pid>/status parsing takes any text too.
  (void)parse_proc_status_groups(text);
  return 0;
}
