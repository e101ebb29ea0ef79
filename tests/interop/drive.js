#!/usr/bin/env node
// The rig's drive node (0x10) played by an independent CANopen stack: the npm package `canopen`
// (node-canopen: CiA 301 device from an EDS, SDO server, PDOs, NMT, heartbeat) over the npm
// package `socketcan`, with a small CiA 402 state machine and the torque response written here.
// rigdrived must boot it by SDO and control the rig through it (docs/interop.md).
//
//   node drive.js --rig vcan0 --shaft vcan1 --eds config/eds/rig_drive.eds --report FILE
//                 [--node 16] [--shaft-wait-ms 8]
//
// The plant stays in `rigdrive-sim run --external-drive vcan1`: this drive sends the torque it
// applies on the motor shaft bus (0x100) and reports the rotor angle/rate the simulator publishes
// there (0x101) in its TPDOs (docs/can-protocol.md, "The motor shaft").
//
// What node-canopen 6.2.1 lacks is handled in canopen_harness.js (shared with encoder.js), not in
// rigdrived (docs/interop.md). One gap is left as it is: transmission type 0xFF is ignored (no
// event drives it); not needed, rigdrived maps every PDO with type 1; the report lists each PDO's
// type so a test sees one left at 0xFF.
'use strict';

const { NmtState } = require('canopen');
const { parseArgs, loadEds, HarnessNode } = require('./canopen_harness');

const name = 'drive.js';  // prefixes every line it writes
const opts = parseArgs(name, 0x10);
const id = opts.node;
const { eds, added } = loadEds(name, opts);

// ---- the report the test reads (the shared counters are kept by canopen_harness.js) ----
const stats = {
  boot_ups_sent: 0, syncs: 0, syncs_with_fresh_shaft: 0, rpdos: 0, rpdos_enabled: 0,
  shaft_states: 0, shaft_torques_sent: 0, sdo_requests: 0, sdo_downloads: [],
  max_rx_lag_ms: 0, frames_late_20ms: 0, max_event_loop_stall_ms: 0,
  guarded_aborts: [], exceptions: [], max_abs_torque_permille: 0,
};

// ---- CiA 402 (CiA 402-2 §8.4 figure 5 / table 28; statusword table 30) ----
const St = {
  SOD: 'switch_on_disabled', RTSO: 'ready_to_switch_on', SO: 'switched_on',
  OE: 'operation_enabled', QSA: 'quick_stop_active', FAULT: 'fault',
};
// Bits 0-6 per state, plus 4 (voltage enabled) where powered and 9 (remote).
const kStatusword = {
  [St.SOD]: 0x0040, [St.RTSO]: 0x0031, [St.SO]: 0x0033, [St.OE]: 0x0037,
  [St.QSA]: 0x0017, [St.FAULT]: 0x0008,
};
let state = St.SOD;
let lastControlword = 0;
let appliedPermille = 0;
function cia402(cw) {
  const edge = (cw & 0x80) !== 0 && (lastControlword & 0x80) === 0;
  lastControlword = cw;
  if (state === St.FAULT) {
    if (edge) state = St.SOD;  // 15
    return;
  }
  const disableVoltage = (cw & 0x02) === 0;
  const quickStop = (cw & 0x06) === 0x02;
  const shutdown = (cw & 0x87) === 0x06;
  const switchOn = (cw & 0x8F) === 0x07;
  const enable = (cw & 0x8F) === 0x0F;
  switch (state) {
    case St.SOD: if (shutdown) state = St.RTSO; break;  // 2
    case St.RTSO:
      if (disableVoltage || quickStop) state = St.SOD;  // 7
      else if (switchOn) state = St.SO;  // 3
      else if (enable) state = St.OE;  // 3 + 4
      break;
    case St.SO:
      if (disableVoltage || quickStop) state = St.SOD;  // 10
      else if (shutdown) state = St.RTSO;  // 6
      else if (enable) state = St.OE;  // 4
      break;
    case St.OE:
      if (disableVoltage) state = St.SOD;  // 9
      else if (quickStop) state = St.QSA;  // 11
      else if (shutdown) state = St.RTSO;  // 8
      else if (switchOn) state = St.SO;  // 5
      break;
    case St.QSA:
      if (disableVoltage) state = St.SOD;  // 12
      else if (enable) state = St.OE;  // 16
      break;
  }
}
function i16(v) { return (v << 16) >> 16; }
// Torque response: only in operation enabled and mode 10 (cyclic synchronous torque), clamped to
// the max torque 0x6072, in per mille of the rated torque 0x6076 (mN m).
function applyTorque() {
  const mode = device.getValue(0x6060);
  const target = i16(device.getValue(0x6071));
  const max = device.getValue(0x6072);
  appliedPermille = (state === St.OE && mode === 10) ? Math.max(-max, Math.min(max, target)) : 0;
  stats.max_abs_torque_permille = Math.max(stats.max_abs_torque_permille, Math.abs(appliedPermille));
  const torqueUnm = Math.round(appliedPermille * device.getValue(0x6076));  // 1e-3 * 1e-3 N m
  const f = Buffer.alloc(5);
  f.writeInt32LE(torqueUnm, 0);
  f.writeUInt8(state === St.OE ? 1 : 0, 4);
  node.sendShaft(0x100, f);
  ++stats.shaft_torques_sent;
}

// ---- SYNC: the TPDOs carry the rotor sample the simulator publishes for this SYNC (0x101) ----
let rotor = { alpha: 0, alphaDot: 0 };
function answerSync(m, fresh) {
  if (fresh) ++stats.syncs_with_fresh_shaft;
  device.setValue(0x6064, rotor.alpha);
  device.setValue(0x606C, rotor.alphaDot);
  device.setValue(0x6041, kStatusword[state] | 0x0200);
  device.setValue(0x6077, appliedPermille);
  device.setValue(0x6061, device.getValue(0x6060));
  node.receive(m);
}

function onNmtState(s, prev) {
  if (s === NmtState.PRE_OPERATIONAL && prev === NmtState.INITIALIZING) {
    state = St.SOD;  // the drive restarts its CiA 402 machine with the node (and boots up)
  }
  if (s === NmtState.OPERATIONAL) node.setRigFilters();
  if (s !== NmtState.OPERATIONAL && prev === NmtState.OPERATIONAL) {
    state = state === St.FAULT ? St.FAULT : St.SOD;  // no more RPDOs: torque off
    applyTorque();
  }
}

// Besides NMT, SYNC and the SDO requests the drive's CAN controller takes its RPDO: 0x200+id
// and the COB-ID as mapped when the node starts (the filters are set again then).
function rigFilterIds() {
  const ids = [0x200 + id];
  const rpdo = eds.getEntry(0x1400) && eds.getEntry(0x1400)[1].value;
  if (rpdo !== undefined && (rpdo >>> 31) === 0) ids.push(rpdo & 0x7FF);
  return ids;
}

// The RPDO (0x6040 controlword, 0x6071 target torque), once the stack has stored it.
function afterReceive(m) {
  const rpdoCob = device.getValueArray(0x1400, 1);
  const isRpdo = (rpdoCob >>> 31) === 0 && m.id === (rpdoCob & 0x7FF);
  if (node.nmtState === NmtState.OPERATIONAL && isRpdo) {
    ++stats.rpdos;
    cia402(device.getValue(0x6040));
    if (state === St.OE) ++stats.rpdos_enabled;
    applyTorque();
  }
}

function report() {
  return {
    node: id, nmt_state: node.nmtState, cia402_state: state,
    added_objects: added,
    modes_of_operation: device.getValue(0x6060),
    interpolation_period: [device.getValueArray(0x60C2, 1), device.getValueArray(0x60C2, 2)],
    heartbeat_producer_ms: device.getValue(0x1017),
    rpdo1: node.pdoReport(0x1400), tpdo1: node.pdoReport(0x1800), tpdo2: node.pdoReport(0x1801),
    ...stats,
  };
}

const node = new HarnessNode({
  name, opts, eds, added, stats, shaftId: 0x101, shaftLabel: 'motor shaft',
  hooks: { answerSync, report, onNmtState, rigFilterIds, afterReceive },
});
const device = node.device;
node.shaft.addListener('onMessage', (m) => {
  if (m.id !== 0x101 || m.data.length !== 8) return;
  rotor = { alpha: m.data.readInt32LE(0), alphaDot: m.data.readInt32LE(4) };
  ++stats.shaft_states;
  node.sampled(m);
});
node.start();
