#include "rigdrive/hal/slave/object_dictionary.hpp"

#include <algorithm>

namespace rigdrive::hal {

namespace {
bool is_comm(uint16_t i) noexcept {
  return (i >= 0x1400 && i <= 0x15FF) || (i >= 0x1800 && i <= 0x19FF);
}
bool is_map(uint16_t i) noexcept {
  return (i >= 0x1600 && i <= 0x17FF) || (i >= 0x1A00 && i <= 0x1BFF);
}
bool is_tpdo_area(uint16_t i) noexcept {
  return i >= 0x1800;
}
uint64_t raw_of(const std::vector<uint8_t>& b) noexcept {
  uint64_t v = 0;
  for (std::size_t i = 0; i < b.size() && i < 8; ++i) v |= static_cast<uint64_t>(b[i]) << (8 * i);
  return v;
}
int64_t sign_extend(uint64_t v, std::size_t bytes) noexcept {
  if (bytes == 0 || bytes >= 8) return static_cast<int64_t>(v);
  const uint64_t sign = uint64_t{1} << (bytes * 8 - 1);
  const uint64_t mask = (uint64_t{1} << (bytes * 8)) - 1;
  v &= mask;
  return static_cast<int64_t>((v ^ sign) - sign);
}
}  // namespace

ObjectDictionary::ObjectDictionary(const Eds& eds) : node_id_(eds.node_id) {
  for (const auto& [index, o] : eds.objects) types_[index] = o.type;
  for (const auto& [key, e] : eds.entries) values_[key] = Value{e, e.value};
}

ObjectDictionary::Value* ObjectDictionary::find(uint16_t index, uint8_t sub) noexcept {
  auto it = values_.find({index, sub});
  return it == values_.end() ? nullptr : &it->second;
}
const ObjectDictionary::Value* ObjectDictionary::find(uint16_t index, uint8_t sub) const noexcept {
  auto it = values_.find({index, sub});
  return it == values_.end() ? nullptr : &it->second;
}

const EdsEntry* ObjectDictionary::info(uint16_t index, uint8_t sub) const noexcept {
  const Value* v = find(index, sub);
  return v ? &v->info : nullptr;
}

std::optional<uint64_t> ObjectDictionary::get_unsigned(uint16_t index, uint8_t sub) const noexcept {
  const Value* v = find(index, sub);
  if (!v || !size_of(v->info.data_type)) return std::nullopt;
  return raw_of(v->bytes);
}

std::optional<int64_t> ObjectDictionary::get_signed(uint16_t index, uint8_t sub) const noexcept {
  const Value* v = find(index, sub);
  if (!v || !size_of(v->info.data_type)) return std::nullopt;
  return sign_extend(raw_of(v->bytes), v->bytes.size());
}

bool ObjectDictionary::set(uint16_t index, uint8_t sub, uint64_t raw) noexcept {
  Value* v = find(index, sub);
  if (!v || !size_of(v->info.data_type)) return false;
  for (std::size_t i = 0; i < v->bytes.size(); ++i)
    v->bytes[i] = static_cast<uint8_t>(raw >> (8 * i));
  return true;
}

void ObjectDictionary::reset_communication() {
  for (auto& [key, v] : values_) {
    if (key.first >= 0x1000 && key.first <= 0x1FFF) v.bytes = v.info.value;
  }
}

void ObjectDictionary::reset_all() {
  for (auto& [key, v] : values_) v.bytes = v.info.value;
}

uint32_t ObjectDictionary::sdo_read(uint16_t index, uint8_t sub, std::vector<uint8_t>& out) {
  const Value* v = find(index, sub);
  if (!v) return types_.count(index) != 0 ? sdo_abort::kNoSubIndex : sdo_abort::kNoObject;
  if (!readable(v->info.access)) return sdo_abort::kWriteOnly;
  out = v->bytes;
  return 0;
}

uint32_t ObjectDictionary::sdo_write(uint16_t index, uint8_t sub, std::span<const uint8_t> data) {
  Value* v = find(index, sub);
  if (!v) return types_.count(index) != 0 ? sdo_abort::kNoSubIndex : sdo_abort::kNoObject;
  if (!writable(v->info.access)) return sdo_abort::kReadOnly;
  const auto size = size_of(v->info.data_type);
  if (size) {
    if (data.size() > *size) return sdo_abort::kTypeLengthHigh;
    if (data.size() < *size) return sdo_abort::kTypeLengthLow;
    const uint64_t raw = *le_value(data);
    const int64_t value =
        is_signed(v->info.data_type) ? sign_extend(raw, *size) : static_cast<int64_t>(raw);
    if (v->info.low_limit && value < *v->info.low_limit) return sdo_abort::kValueLow;
    if (v->info.high_limit && value > *v->info.high_limit) return sdo_abort::kValueHigh;
    if (is_comm(index) || is_map(index)) {
      if (const uint32_t code = check_pdo_write(index, sub, raw); code != 0) return code;
    }
  } else if (data.size() > 1024) {
    return sdo_abort::kTypeLengthHigh;
  }
  v->bytes.assign(data.begin(), data.end());
  return 0;
}

uint32_t ObjectDictionary::check_pdo_write(uint16_t index, uint8_t sub,
                                           uint64_t value) const noexcept {
  if (is_comm(index)) {
    const uint64_t cur = get_unsigned(index, 1).value_or(kCobIdInvalid);
    if (sub == 1) {
      if ((value & kCobIdExtended) != 0) return sdo_abort::kValueRange;
      const bool cur_valid = (cur & kCobIdInvalid) == 0;
      const bool new_valid = (value & kCobIdInvalid) == 0;
      // A valid PDO keeps its identifier: disable it first (CiA 301 §7.5.2.35).
      if (cur_valid && new_valid && (value & 0x7FF) != (cur & 0x7FF)) {
        return sdo_abort::kValueRange;
      }
    }
    if (sub == 2 && value >= 0xF1 && value <= 0xFD) return sdo_abort::kValueRange;  // reserved
    return 0;
  }
  const auto comm = static_cast<uint16_t>(index - 0x200);
  const bool valid = (get_unsigned(comm, 1).value_or(kCobIdInvalid) & kCobIdInvalid) == 0;
  if (valid) return sdo_abort::kValueRange;  // mapping of an enabled PDO
  const bool transmit = is_tpdo_area(index);
  auto check_entry = [&](uint64_t m) -> uint32_t {
    if (m == 0) return 0;
    const auto oi = static_cast<uint16_t>(m >> 16);
    const auto os = static_cast<uint8_t>((m >> 8) & 0xFF);
    const auto bits = static_cast<unsigned>(m & 0xFF);
    const Value* t = find(oi, os);
    if (!t) return types_.count(oi) != 0 ? sdo_abort::kNoSubIndex : sdo_abort::kNoObject;
    if (!t->info.pdo_mapping) return sdo_abort::kNotMappable;
    if (transmit ? !readable(t->info.access) : !writable(t->info.access)) {
      return sdo_abort::kNotMappable;
    }
    const auto sz = size_of(t->info.data_type);
    if (!sz || *sz * 8 != bits) return sdo_abort::kNotMappable;
    return 0;
  };
  if (sub == 0) {
    if (value > kMaxPdoEntries) return sdo_abort::kValueRange;
    unsigned bits = 0;
    for (uint8_t i = 1; i <= value; ++i) {
      const uint64_t m = get_unsigned(index, i).value_or(0);
      if (const uint32_t c = check_entry(m); c != 0) return c;
      bits += static_cast<unsigned>(m & 0xFF);
    }
    return bits > 64 ? sdo_abort::kPdoLength : 0;
  }
  if (get_unsigned(index, 0).value_or(0) != 0) return sdo_abort::kValueRange;  // count first 0
  return check_entry(value);
}

PdoConfig ObjectDictionary::pdo(uint16_t comm, uint16_t map) const noexcept {
  PdoConfig p;
  const auto cob = get_unsigned(comm, 1);
  const auto n = get_unsigned(map, 0);
  if (!cob || !n) return p;
  p.present = true;
  p.valid = (*cob & kCobIdInvalid) == 0;
  p.cob_id = static_cast<uint32_t>(*cob & 0x7FF);
  p.transmission_type = static_cast<uint8_t>(get_unsigned(comm, 2).value_or(0xFF));
  p.count = static_cast<uint8_t>(std::min<uint64_t>(*n, kMaxPdoEntries));
  for (uint8_t i = 0; i < p.count; ++i) {
    const uint64_t m = get_unsigned(map, static_cast<uint8_t>(i + 1)).value_or(0);
    p.entries[i] = PdoEntry{static_cast<uint16_t>(m >> 16), static_cast<uint8_t>((m >> 8) & 0xFF),
                            static_cast<uint8_t>(m & 0xFF)};
  }
  return p;
}

PdoConfig ObjectDictionary::tpdo(uint8_t number) const noexcept {
  return pdo(static_cast<uint16_t>(0x1800 + number - 1),
             static_cast<uint16_t>(0x1A00 + number - 1));
}
PdoConfig ObjectDictionary::rpdo(uint8_t number) const noexcept {
  return pdo(static_cast<uint16_t>(0x1400 + number - 1),
             static_cast<uint16_t>(0x1600 + number - 1));
}

bool ObjectDictionary::pack(const PdoConfig& p, CanFrame& out) const noexcept {
  if (!p.present || !p.valid || p.total_bits() > 64) return false;
  out = CanFrame{};
  out.id = p.cob_id;
  std::size_t at = 0;
  for (uint8_t i = 0; i < p.count; ++i) {
    const PdoEntry& e = p.entries[i];
    const std::size_t n = e.bits / 8u;
    if (const Value* v = find(e.index, e.sub)) {
      for (std::size_t b = 0; b < n && b < v->bytes.size(); ++b) out.data[at + b] = v->bytes[b];
    }
    at += n;
  }
  out.dlc = static_cast<uint8_t>(at);
  return true;
}

bool ObjectDictionary::unpack(const PdoConfig& p, const CanFrame& f) noexcept {
  if (!p.present || !p.valid || p.total_bits() > 64) return false;
  if (static_cast<unsigned>(f.dlc) * 8 < p.total_bits()) return false;
  std::size_t at = 0;
  for (uint8_t i = 0; i < p.count; ++i) {
    const PdoEntry& e = p.entries[i];
    const std::size_t n = e.bits / 8u;
    if (Value* v = find(e.index, e.sub)) {
      for (std::size_t b = 0; b < n && b < v->bytes.size(); ++b) v->bytes[b] = f.data[at + b];
    }
    at += n;
  }
  return true;
}

}  // namespace rigdrive::hal
