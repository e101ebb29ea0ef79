#!/usr/bin/env node
// The rig's stator encoder (0x20) played by an independent CANopen stack: the npm package
// `canopen` (node-canopen: CiA 301 device from an EDS, SDO server, PDOs, NMT, heartbeat) over the
// npm package `socketcan`, as a CiA 406 multi-turn rotary encoder (position 0x6004, speed 0x6030
// sub 1, both in its measuring units 0x6001 per revolution). rigdrived must boot it by SDO and
// read the stator through it (docs/interop.md).
//
//   node encoder.js --rig vcan0 --shaft vcan1 --eds config/eds/cia406_encoder.eds --report FILE
//                   [--node 32] [--shaft-wait-ms 8]
//
// The plant stays in `rigdrive-sim run --external-encoder vcan1`: the simulator publishes the
// stator angle/rate it would measure for each SYNC on the shaft bus (0x102, 2^20 counts per
// revolution), this encoder converts them to its own unit and sends them in its TPDOs
// (docs/can-protocol.md, "The motor shaft").
//
// What node-canopen 6.2.1 lacks is handled in canopen_harness.js (shared with drive.js), not in
// rigdrived (docs/interop.md). Transmission type 0xFF is ignored by the stack: not needed,
// rigdrived maps TPDO1 with type 1; the report lists its type. (The EDS's vendor default 0xFE
// makes the stack send TPDO1 on every change of a mapped object: on each SYNC here, for a master
// that does not remap.)
// It has no multi-turn register of its own: the position is kept unwrapped here, in 2^20 counts
// per revolution, from the int32 steps between successive 0x102 frames.
'use strict';

const { parseArgs, loadEds, fail, HarnessNode } = require('./canopen_harness');

const name = 'encoder.js';  // prefixes every line it writes
const opts = parseArgs(name, 0x20);
const id = opts.node;
const { eds, added } = loadEds(name, opts);
// The CiA 406 objects this encoder serves: without them it has nothing to say.
if (!eds.getEntry(0x6001)) fail(name, `${opts.eds}: no 0x6001 (measuring units per revolution)`);
if (!eds.getEntry(0x6004)) fail(name, `${opts.eds}: no 0x6004 (position value)`);
if (!eds.getSubEntry(0x6030, 1)) fail(name, `${opts.eds}: no 0x6030 sub 1 (speed value)`);

// ---- the report the test reads (the shared counters are kept by canopen_harness.js) ----
const stats = {
  boot_ups_sent: 0, syncs: 0, syncs_with_fresh_stator: 0, stator_states: 0, stator_rejected: 0,
  sdo_requests: 0, sdo_downloads: [], speed_clamps: 0, zero_resolution_syncs: 0,
  last_position: 0, last_speed: 0, max_rx_lag_ms: 0, frames_late_20ms: 0,
  max_event_loop_stall_ms: 0, guarded_aborts: [], exceptions: [],
};

// An encoder has no RPDO: on the rig bus it takes only NMT, SYNC and its SDO requests.
const node = new HarnessNode({
  name, opts, eds, added, stats, shaftId: 0x102, shaftLabel: 'stator shaft',
  hooks: { answerSync, report },
});
const device = node.device;

// ---- the encoder's unit: 0x6001 measuring units per revolution ----
// counts (2^20 per revolution) × res / 2^20, rounded half to even as std::nearbyint does in the
// simulator's own encoder. In BigInt: a long multi-turn run times a large 0x6001 exceeds 2^53.
const k2p20 = 1n << 20n;
function toUnits(counts, res) {
  const num = BigInt(counts) * BigInt(res);
  let q = num / k2p20;  // truncated toward zero
  const r = num - q * k2p20;
  const twice = 2n * (r < 0n ? -r : r);
  if (twice > k2p20 || (twice === k2p20 && (q & 1n) !== 0n)) q += num < 0n ? -1n : 1n;
  return q;
}
let resolution = device.getValue(0x6001);
let zeroResolutionSeen = false;
function setEncoderObjects() {
  // Re-read every time: a master may write 0x6001 by SDO (CiA 406 scaling).
  resolution = device.getValue(0x6001);
  let position = 0;
  let speed = 0;
  if (resolution === 0) {
    // No unit to convert to: send 0 (and say so once).
    ++stats.zero_resolution_syncs;
    if (!zeroResolutionSeen) node.trace('0x6001 = 0: position and speed sent as 0');
    zeroResolutionSeen = true;
  } else {
    // 0x6004 UNSIGNED32 wraps like a real multi-turn register; 0x6030 sub 1 is INTEGER16.
    position = Number(BigInt.asUintN(32, toUnits(stator.unwrapped, resolution)));
    let s = toUnits(stator.rate, resolution);
    if (s > 32767n || s < -32768n) {
      ++stats.speed_clamps;
      s = s > 0n ? 32767n : -32768n;
    }
    speed = Number(s);
  }
  device.setValue(0x6004, position);
  device.setValueArray(0x6030, 1, speed);
  stats.last_position = position;
  stats.last_speed = speed;
}

// ---- SYNC: the TPDOs carry the stator sample the simulator publishes for this SYNC (0x102) ----
// theta unwrapped in 2^20 counts per revolution (a JS number: exact to 2^53, 2^33 revolutions).
let stator = { last: null, unwrapped: 0, rate: 0 };
function answerSync(m, fresh) {
  if (fresh) ++stats.syncs_with_fresh_stator;
  node.guarded(() => {
    setEncoderObjects();
    device.receive(m);
  });
}
node.shaft.addListener('onMessage', (m) => {
  if (m.id !== 0x102) return;
  if (m.data.length !== 8) {
    ++stats.stator_rejected;
    return;
  }
  // Every sample, in any NMT state: the multi-turn count must not miss a wrap.
  const theta = m.data.readInt32LE(0);
  const unwrapped = stator.last === null ? theta : stator.unwrapped + ((theta - stator.last) | 0);
  stator = { last: theta, unwrapped, rate: m.data.readInt32LE(4) };
  ++stats.stator_states;
  node.sampled(m);
});

function report() {
  return {
    node: id, nmt_state: node.nmtState,
    added_objects: added,
    resolution,
    heartbeat_producer_ms: device.getValue(0x1017),
    tpdo1: node.pdoReport(0x1800),
    theta_unwrapped_counts: stator.unwrapped,
    ...stats,
  };
}

node.start();
