// EDS/DCF reader (hal/src/canopen/eds.cpp) and the object dictionary / SDO server built from what
// it accepts. Any text either parses or gives an EdsError with a message and a line inside the
// text; every accepted fixed-size entry has a value of its type's size; the dictionary then serves
// any request frame from the rest of the input with an 8-byte answer on 0x580 + id, and
// check_eds_for_role never fails without naming an object.
#include <string>
#include <string_view>

#include "fuzz_check.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/master/node_boot.hpp"
#include "rigdrive/hal/slave/object_dictionary.hpp"

using namespace rigdrive::hal;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  // The first byte picks the node id, then: text up to the first 0xFF byte, frames after it.
  if (size == 0) return 0;
  const uint8_t node = static_cast<uint8_t>(1 + data[0] % 127);
  std::string_view all(reinterpret_cast<const char*>(data + 1), size - 1);
  const std::size_t cut = all.find('\xFF');
  const std::string_view text = all.substr(0, cut);
  const std::string_view frames =
      cut == std::string_view::npos ? std::string_view{} : all.substr(cut + 1);
  std::size_t lines = 1;
  for (char c : text) lines += c == '\n';
  const EdsResult r = parse_eds(text, "fuzz.eds", node);
  if (const auto* e = std::get_if<EdsError>(&r)) {
    FUZZ_CHECK(!e->message.empty(), "empty message");
    FUZZ_CHECK(e->line >= 0 && static_cast<std::size_t>(e->line) <= lines, "line %d of %zu",
               e->line, lines);
    FUZZ_CHECK(e->file == "fuzz.eds", "file name");
    return 0;
  }
  const Eds& eds = std::get<Eds>(r);
  for (const auto& [key, entry] : eds.entries) {
    if (const auto sz = size_of(entry.data_type)) {
      FUZZ_CHECK(entry.value.size() == *sz, "0x%04X sub %u: %zu bytes for a %zu-byte type",
                 key.first, key.second, entry.value.size(), *sz);
    }
  }
  for (const NodeRole role : kNodeRoles) {
    if (auto e = check_eds_for_role(eds, role)) FUZZ_CHECK(!e->object.empty(), "no object named");
  }
  ObjectDictionary od(eds);
  SdoServer server(node, od);
  for (std::size_t at = 0; at + 9 <= frames.size(); at += 9) {
    CanFrame f;
    f.id = cob_sdo_rx(node);
    f.dlc = static_cast<uint8_t>(static_cast<uint8_t>(frames[at]) % 9);
    for (int i = 0; i < 8; ++i) f.data[i] = static_cast<uint8_t>(frames[at + 1 + i]);
    if (auto resp = server.on_frame(f)) {
      FUZZ_CHECK(resp->id == cob_sdo_tx(node) && resp->dlc == 8, "answer id 0x%x dlc %u", resp->id,
                 resp->dlc);
    }
    for (uint8_t n = 1; n <= 4; ++n) {
      CanFrame out;
      if (od.pack(od.tpdo(n), out)) FUZZ_CHECK(out.dlc <= 8, "TPDO of %u bytes", out.dlc);
    }
  }
  return 0;
}
