// A device's object dictionary built from its EDS, served over SDO: values, access rights, sizes
// and limits checked with the standard abort codes, and the PDO parameter rules of CiA 301
// §7.5.2.35/36 (a mapping is changed only while the PDO is disabled and its count is 0; a valid
// PDO keeps its COB-ID; mapped objects must exist, be mappable and fit 64 bits). PDO frames are
// packed from / unpacked into the dictionary as the mapping says.
//
// Values are preallocated when the dictionary is built: reading, packing and unpacking do not
// allocate (an SDO write of a string may). Not thread-safe; one owner.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

inline constexpr uint32_t kCobIdInvalid = 0x80000000u;   // PDO COB-ID bit 31: PDO does not exist
inline constexpr uint32_t kCobIdExtended = 0x20000000u;  // bit 29: 29-bit identifier

// One PDO as the dictionary configures it.
struct PdoConfig {
  bool present = false;  // the communication and mapping objects exist
  bool valid = false;    // COB-ID bit 31 clear
  uint32_t cob_id = 0;   // 11-bit identifier
  uint8_t transmission_type = 0;
  uint8_t count = 0;
  std::array<PdoEntry, kMaxPdoEntries> entries{};
  [[nodiscard]] unsigned total_bits() const noexcept {
    unsigned b = 0;
    for (uint8_t i = 0; i < count; ++i) b += entries[i].bits;
    return b;
  }
};

class ObjectDictionary final : public SdoObjectAccess {
 public:
  explicit ObjectDictionary(const Eds& eds);

  // SDO access with the standard checks (0 or an abort code).
  uint32_t sdo_read(uint16_t index, uint8_t sub, std::vector<uint8_t>& out) override;
  uint32_t sdo_write(uint16_t index, uint8_t sub, std::span<const uint8_t> data) override;

  // Local (device-side) access: no access-right checks, no allocation.
  [[nodiscard]] const EdsEntry* info(uint16_t index, uint8_t sub) const noexcept;
  [[nodiscard]] std::optional<uint64_t> get_unsigned(uint16_t index, uint8_t sub) const noexcept;
  [[nodiscard]] std::optional<int64_t> get_signed(uint16_t index, uint8_t sub) const noexcept;
  bool set(uint16_t index, uint8_t sub, uint64_t raw) noexcept;  // false: no such fixed-size entry

  // Restores the EDS defaults of the communication area (0x1000-0x1FFF; NMT reset
  // communication) or of everything (reset node).
  void reset_communication();
  void reset_all();

  [[nodiscard]] PdoConfig tpdo(uint8_t number) const noexcept;  // 1-based
  [[nodiscard]] PdoConfig rpdo(uint8_t number) const noexcept;
  // The TPDO frame from the current values; false if the PDO is absent or invalid.
  bool pack(const PdoConfig& pdo, CanFrame& out) const noexcept;
  // Writes a received RPDO into the mapped objects; false if the frame is shorter than the
  // mapping (CiA 301: such a PDO is not processed) or the PDO is invalid.
  bool unpack(const PdoConfig& pdo, const CanFrame& frame) noexcept;

  [[nodiscard]] uint8_t node_id() const noexcept { return node_id_; }

 private:
  struct Value {
    EdsEntry info;
    std::vector<uint8_t> bytes;
  };
  Value* find(uint16_t index, uint8_t sub) noexcept;
  const Value* find(uint16_t index, uint8_t sub) const noexcept;
  PdoConfig pdo(uint16_t comm, uint16_t map) const noexcept;
  uint32_t check_pdo_write(uint16_t index, uint8_t sub, uint64_t value) const noexcept;

  uint8_t node_id_;
  std::map<uint16_t, ObjectType> types_;
  std::map<std::pair<uint16_t, uint8_t>, Value> values_;
};

}  // namespace rigdrive::hal
