// The boot of one CANopen slave by the master (CiA 302-2 "boot slave" as lely-core's nmt_boot.c
// does it, reduced to what the rig needs), over SDO:
//   1. NMT reset communication to the node and wait for its boot-up message (or, with
//      reset_communication = false, only wait for a boot-up / any heartbeat of the node);
//   2. read 0x1000 device type and 0x1018 identity (vendor, product, revision) and compare them
//      with the configuration;
//   3. write heartbeat producer 0x1017 and consumer 0x1016 (the master's heartbeat);
//   4. remap every PDO of the node in the signal map's plan (codec/signal_map.hpp; the rigdrive
//      layout kRigPdos by default) in the standard order: COB-ID with bit 31 set (disable),
//      mapping count 0, each entry, mapping count, transmission type 1, COB-ID without bit 31
//      (enable); disable every other PDO the node has (read its COB-ID, write it with bit 31
//      set); write the config's objects of the node (NodeBootConfig::writes); then read the units
//      the map takes from the device (a CiA 406 encoder's 0x6001, a CiA 404 channel's
//      0x6131/0x6132, a drive's 0x608F);
//   5. the drive: 0x6060 = 10 (cyclic synchronous torque), 0x60C2 = the loop period, read 0x6076
//      rated torque and 0x6072 max torque (the torque scaling follows the drive), check 0x6502
//      bit 9 (CST supported);
//   6. NMT start of the node.
// Any abort, timeout or mismatch stops that node's boot with a message naming the node, the
// object and the abort code. Non-RT: it blocks on the bus for up to a few SDO timeouts per object
// and allocates; the daemon runs it before the RT loop starts (docs/can-protocol.md).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::hal {

struct NodeBootConfig {
  NodeRole role = NodeRole::drive;
  uint8_t node_id = 0;
  uint8_t master_id = 0x01;
  // Expected identity; nullopt = not checked. 0x1000 is compared as a whole 32-bit value.
  std::optional<uint32_t> device_type;
  std::optional<uint32_t> vendor_id;
  std::optional<uint32_t> product_code;
  std::optional<uint32_t> revision;
  // Where each expected value comes from (device type, vendor, product, revision): "config",
  // "EDS" (the default of 0x1000 / 0x1018 in the node's EDS, when the config gives none), or ""
  // (not checked). Status shows it.
  std::array<std::string, 4> identity_from{};
  uint16_t heartbeat_producer_ms = 100;  // 0x1017
  uint16_t heartbeat_consumer_ms = 0;    // 0x1016 sub 1 for the master's heartbeat (0 = off)
  int64_t loop_period_ns = 1'000'000;    // 0x60C2 (drive)
  bool reset_communication = true;
  // The node's PDOs (its part of the signal map's plan); nullopt: its PDOs in kRigPdos.
  std::optional<std::vector<PdoLayout>> pdos;
  // The PDOs the node has (its EDS: 0x1800.. / 0x1400.. present). Each one the map does not use
  // is disabled after the remap (COB-ID bit 31), so that a vendor default (an event-timer TPDO)
  // does not keep sending into the loop's bus time. 0: none is touched.
  uint8_t tpdos = 0;
  uint8_t rpdos = 0;
  // Objects written after the remap and before the checks that read them (config
  // bus.canopen.nodes.ROLE.sdo; lely's dcfgen "sdo" list): index, sub, value, size in bytes.
  struct Write {
    uint16_t index = 0;
    uint8_t sub = 0;
    uint64_t value = 0;
    uint8_t size = 4;
  };
  std::vector<Write> writes;
  // The node's signals whose scale the device defines (DeviceUnit other than none and the
  // drive's torque, which step 5 reads): each read after the remap.
  std::vector<std::pair<Signal, SignalSpec>> device_units;
  int64_t boot_up_timeout_ns = 2'000'000'000;
  SdoClientTransfer::Options sdo{};
};

struct BootResult {
  bool ok = false;
  std::string message;  // "drive (node 0x10): ..." on failure; "booted" when ok
  uint16_t index = 0;   // the object that failed (0 if none)
  uint8_t sub = 0;
  uint32_t abort_code = 0;
  // Read from the drive.
  uint32_t rated_torque_mnm = 0;     // 0x6076
  uint16_t max_torque_permille = 0;  // 0x6072
  // The scales read for device_units (SI per count, motor side), by Signal; 0 = not read.
  std::array<double, kSignalCount> device_scale{};
  int sdo_transfers = 0;
  int sdo_retries = 0;
  int pdos_disabled = 0;  // PDOs the map does not use that were on and are now off
};

// 0x60C2 as (value, index): period = value * 10^index s, exactly, value 1..255. nullopt if the
// period cannot be written so.
struct InterpolationPeriod {
  uint8_t value = 0;
  int8_t index = 0;
};
std::optional<InterpolationPeriod> interpolation_period(int64_t period_ns) noexcept;

// Blocking boot of one node on bus. pump/now as in SdoChannel (tests; empty = real time).
struct BootHooks {
  std::function<void(int64_t)> pump;
  std::function<int64_t()> now;
  std::function<void(const CanFrame&)> other;  // frames not consumed by the boot
  // The caller's last word on what the boot read (the drive's torque unit), after every check and
  // write and before the NMT start: an error message fails the boot and the node is not started.
  std::function<std::optional<std::string>(const BootResult&)> accept;
};
BootResult boot_node(CanBus& bus, const NodeBootConfig& config, const BootHooks& hooks = {});

// Checks that an EDS has every object the boot of that role writes or reads and every object the
// loop's PDOs map (pdos: the node's part of the plan; nullopt: kRigPdos), and the objects of
// the device units it reads, with a fitting type, access and PDO mapping. The error names the
// file, the line of the object's section (0 when the object is absent) and the object.
std::optional<EdsError> check_eds_for_role(
    const Eds& eds, NodeRole role, const std::optional<std::vector<PdoLayout>>& pdos = std::nullopt,
    const std::vector<std::pair<Signal, SignalSpec>>& device_units = {});
// The node's part of a plan, and its signals with a scale the boot reads (the torque's aside).
std::vector<PdoLayout> pdos_of(const PdoPlan& plan, NodeRole role);
std::vector<std::pair<Signal, SignalSpec>> device_units_of(const SignalMap& map, NodeRole role);

}  // namespace rigdrive::hal
