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
// What node-canopen 6.2.1 lacks, handled here as in drive.js and not in rigdrived
// (docs/interop.md):
//   * no boot-up frame: sent by this harness when the stack enters pre-operational from
//     initialising (power-on, NMT reset node / reset communication);
//   * no $NODEID expansion in an EDS: the EDS is preprocessed into a temporary copy;
//   * a wrong-size expedited (or size-indicated segmented) download of a numeric object throws
//     inside the stack and kills the process: such requests are answered here with the CiA 301
//     abort 0x06070012 / 0x06070013 and never reach it;
//   * transmission type 0xFF is ignored: not needed, rigdrived maps TPDO1 with type 1; the
//     report lists its type. (The EDS's vendor default 0xFE makes the stack send TPDO1 on every
//     change of a mapped object: on each SYNC here, for a master that does not remap.)
//   * without 0x1200 in the EDS it serves no SDO, without 0x1005 it answers no SYNC: both are
//     added to the dictionary when the EDS lacks them (the default SDO server, SYNC 0x080).
// It has no multi-turn register of its own: the position is kept unwrapped here, in 2^20 counts
// per revolution, from the int32 steps between successive 0x102 frames.
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');
const { Device, Eds, NmtState } = require('canopen');
const can = require('socketcan');

function fail(msg) {
  process.stderr.write(`encoder.js: ${msg}\n`);
  process.exit(2);
}

// ---- arguments ----
const opts = { rig: '', shaft: '', eds: '', report: '', node: 0x20, shaftWaitMs: 8 };
{
  const argv = process.argv.slice(2);
  for (let i = 0; i < argv.length; ++i) {
    const a = argv[i];
    const v = argv[i + 1];
    if (v === undefined) fail(`${a}: missing value`);
    ++i;
    if (a === '--rig') opts.rig = v;
    else if (a === '--shaft') opts.shaft = v;
    else if (a === '--eds') opts.eds = v;
    else if (a === '--report') opts.report = v;
    else if (a === '--node' || a === '--shaft-wait-ms') {
      const n = Number(v);
      if (!Number.isInteger(n)) fail(`${a}: '${v}' is not an integer`);
      if (a === '--node') {
        if (n < 1 || n > 127) fail(`--node: ${n} is not in 1..127`);
        opts.node = n;
      } else {
        if (n < 0 || n > 100) fail(`--shaft-wait-ms: ${n} is not in 0..100`);
        opts.shaftWaitMs = n;
      }
    } else fail(`unknown option '${a}' (--rig, --shaft, --eds, --report, --node, --shaft-wait-ms)`);
  }
  for (const k of ['rig', 'shaft', 'eds', 'report']) if (!opts[k]) fail(`--${k} is required`);
}
const id = opts.node;

// ---- EDS: $NODEID expanded (CiA 306 §4.6: "$NODEID+0x180", "0x180+$NODEID") ----
function expandNodeId(text, file) {
  return text.replace(/^(\s*(?:DefaultValue|ParameterValue|LowLimit|HighLimit)\s*=\s*)(.*?)\s*$/gim,
    (line, key, value) => {
      if (!/\$NODEID/i.test(value)) return line;
      let sum = 0;
      for (const term of value.split('+').map((t) => t.trim())) {
        if (/^\$NODEID$/i.test(term)) sum += id;
        else {
          const n = Number(term);
          if (term === '' || !Number.isFinite(n)) fail(`${file}: cannot expand '${value}'`);
          sum += n;
        }
      }
      return `${key}0x${sum.toString(16).toUpperCase()}`;
    });
}
let edsText;
try {
  edsText = fs.readFileSync(opts.eds, 'utf8');
} catch (e) {
  fail(`--eds: ${e.message}`);
}
const expandedPath = path.join(os.tmpdir(), `rigdrive-interop-${process.pid}.eds`);
fs.writeFileSync(expandedPath, expandNodeId(edsText, opts.eds));
const eds = Eds.fromFile(expandedPath);
fs.unlinkSync(expandedPath);
// The CiA 406 objects this encoder serves: without them it has nothing to say.
if (!eds.getEntry(0x6001)) fail(`${opts.eds}: no 0x6001 (measuring units per revolution)`);
if (!eds.getEntry(0x6004)) fail(`${opts.eds}: no 0x6004 (position value)`);
if (!eds.getSubEntry(0x6030, 1)) fail(`${opts.eds}: no 0x6030 sub 1 (speed value)`);
const added = [];
if (!eds.getEntry(0x1200)) {
  eds.addSdoServerParameter(0, 0x580 + id, 0x600 + id, { saveDefault: true });
  added.push('0x1200');
}
if (!eds.getEntry(0x1005)) {
  eds.setSyncCobId(0x80, { saveDefault: true });
  added.push('0x1005');
}

// ---- buses ----
const rig = can.createRawChannel(opts.rig, true);
const shaft = can.createRawChannel(opts.shaft, true);
const send = (ch, cobId, data) => ch.send({ id: cobId, ext: false, rtr: false, data });
const device = new Device({ eds, id, loopback: false });
device.addListener('message', (m) => {
  if (m.id === 0x580 + id) trace(`sdo tx ${m.data.toString('hex')}`);
  send(rig, m.id, m.data);
});
// Diagnostics in encoder.log: SDO traffic and how late frames are handled (kernel rx stamp to now).
const t0 = Date.now();
function trace(what) {
  process.stderr.write(`encoder.js: +${((Date.now() - t0) / 1000).toFixed(3)} s ${what}\n`);
}
function lagMs(m) {
  if (m.ts_sec === undefined) return 0;
  return Date.now() - (m.ts_sec * 1000 + m.ts_usec / 1000);
}

// Kernel filters, as an encoder's CAN controller has them: on the rig bus only NMT, SYNC and the
// SDO requests (an encoder has no RPDO); on the shaft bus 0x102. Every other frame would cost
// the JS event loop time it does not have under TCG.
function setRigFilters() {
  rig.setRxFilters([0x000, 0x080, 0x600 + id].map((i) => ({ id: i, mask: 0x7FF })));
}

// ---- the report the test reads ----
const stats = {
  boot_ups_sent: 0, syncs: 0, syncs_with_fresh_stator: 0, stator_states: 0, stator_rejected: 0,
  sdo_requests: 0, sdo_downloads: [], speed_clamps: 0, zero_resolution_syncs: 0,
  last_position: 0, last_speed: 0, max_rx_lag_ms: 0, frames_late_20ms: 0,
  max_event_loop_stall_ms: 0, guarded_aborts: [], exceptions: [],
};
const hex = (v, w) => '0x' + (v >>> 0).toString(16).toUpperCase().padStart(w, '0');

// ---- boot-up (node-canopen sends none; CiA 301 §7.2.8.3.1, figure 50) ----
let nmtState = NmtState.INITIALIZING;
device.nmt.addListener('changeState', (s) => {
  if (s === NmtState.PRE_OPERATIONAL && nmtState === NmtState.INITIALIZING) {
    send(rig, 0x700 + id, Buffer.from([0x00]));
    ++stats.boot_ups_sent;
  }
  nmtState = s;
});

// ---- SDO guard (node-canopen crashes on a wrong-size download) ----
// Sizes of the numeric types (CiA 301 table 44); the others (strings, domains) take any length.
const kTypeSize = {
  0x01: 1, 0x02: 1, 0x03: 2, 0x04: 4, 0x05: 1, 0x06: 2, 0x07: 4, 0x08: 4, 0x10: 3, 0x11: 8,
  0x12: 5, 0x13: 6, 0x14: 7, 0x15: 8, 0x16: 3, 0x18: 5, 0x19: 6, 0x1A: 7, 0x1B: 8,
};
function guardSdo(data) {
  if (data.length !== 8 || (data[0] >> 5) !== 1) return null;  // download initiate only
  const index = data.readUInt16LE(1);
  const sub = data[3];
  let entry = eds.getEntry(index);
  if (entry && entry.subNumber > 0) entry = entry[sub];
  if (!entry) return null;  // the stack answers 0x06020000 / 0x06090011 itself
  const size = kTypeSize[entry.dataType];
  if (size === undefined) return null;
  const expedited = (data[0] & 0x02) !== 0;
  const indicated = (data[0] & 0x01) !== 0;
  let n;
  if (expedited) {
    if (!indicated) {
      // e = 1, s = 0: "d contains unspecified number of bytes" (CiA 301 §7.2.4.3.3): the
      // object's own size; the stack would take all 4 bytes.
      if (size > 4) return { index, sub, code: 0x06070010 };
      data[0] = 0x23 | ((4 - size) << 2);
      n = size;
    } else n = 4 - ((data[0] >> 2) & 3);
  } else {
    if (!indicated) return null;  // size unknown until the end: the stack checks nothing
    n = data.readUInt32LE(4);
  }
  stats.sdo_downloads.push(`${hex(index, 4)}sub${sub}=` +
    (expedited ? hex(data.readUIntLE(4, Math.min(n, 4) || 1), 2 * Math.min(n, 4)) : `${n} bytes`));
  if (n === size) return null;
  return { index, sub, code: n > size ? 0x06070012 : 0x06070013 };
}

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
    if (!zeroResolutionSeen) trace('0x6001 = 0: position and speed sent as 0');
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

// ---- SYNC: the TPDOs carry the stator sample the simulator publishes for this SYNC ----
// The simulator sends 0x102 after it has handled the SYNC, so the sample of SYNC k is the first
// 0x102 whose kernel receive stamp is later than that of SYNC k (both sockets stamp with the same
// clock). node's event loop is slow under TCG: a timer can fire before an I/O callback that is
// already due, so the give-up path goes through setImmediate (after the poll phase).
const stampUs = (m) => (m.ts_sec === undefined ? Date.now() * 1000 : m.ts_sec * 1e6 + m.ts_usec);
let pending = null;  // { m, ts, timer }
// theta unwrapped in 2^20 counts per revolution (a JS number: exact to 2^53, 2^33 revolutions).
let stator = { last: null, unwrapped: 0, rate: 0, ts: -Infinity };
function releaseSync(fresh) {
  if (!pending) return;
  clearTimeout(pending.timer);
  const m = pending.m;
  pending = null;
  if (fresh) ++stats.syncs_with_fresh_stator;
  guarded(() => {
    setEncoderObjects();
    device.receive(m);
  });
}
function onSync(m) {
  ++stats.syncs;
  releaseSync(false);  // a SYNC still waiting: answer it with the last sample
  pending = { m, ts: stampUs(m), timer: null };
  if (stator.ts >= pending.ts) {
    releaseSync(true);
    return;
  }
  // The wait ends shaftWaitMs after the SYNC's receive stamp (not after this handler ran): a
  // late handler waits less. rigdrived collects the PDOs for half a period (10 ms at 20 ms).
  const mine = pending;
  const delay = Math.max(0, pending.ts / 1000 + opts.shaftWaitMs - Date.now());
  pending.timer = setTimeout(() => setImmediate(() => {
    if (pending === mine) releaseSync(false);
  }), delay);
}
shaft.addListener('onMessage', (m) => {
  if (m.id !== 0x102) return;
  if (m.data.length !== 8) {
    ++stats.stator_rejected;
    return;
  }
  // Every sample, in any NMT state: the multi-turn count must not miss a wrap.
  const theta = m.data.readInt32LE(0);
  const unwrapped = stator.last === null ? theta : stator.unwrapped + ((theta - stator.last) | 0);
  stator = { last: theta, unwrapped, rate: m.data.readInt32LE(4), ts: stampUs(m) };
  ++stats.stator_states;
  if (pending && stator.ts >= pending.ts) releaseSync(true);
});

function guarded(fn) {
  try {
    fn();
  } catch (e) {
    // Counted and reported: a test requires none (each would be a gap of the harness).
    stats.exceptions.push(String(e && e.stack || e).split('\n')[0]);
    process.stderr.write(`encoder.js: exception in node-canopen: ${e && e.stack || e}\n`);
  }
}

rig.addListener('onMessage', (m) => {
  if (m.ext || m.rtr) return;
  const cob = m.id;
  const lag = lagMs(m);
  stats.max_rx_lag_ms = Math.max(stats.max_rx_lag_ms, lag);
  if (lag > 20) ++stats.frames_late_20ms;
  if (cob === 0x600 + id) {
    trace(`sdo rx ${m.data.toString('hex')} (${lag.toFixed(1)} ms after rx)`);
    ++stats.sdo_requests;
    const abort = guardSdo(m.data);
    if (abort) {
      const f = Buffer.alloc(8);
      f.writeUInt8(0x80, 0);
      f.writeUInt16LE(abort.index, 1);
      f.writeUInt8(abort.sub, 3);
      f.writeUInt32LE(abort.code, 4);
      send(rig, 0x580 + id, f);
      stats.guarded_aborts.push(`${hex(abort.index, 4)}sub${abort.sub}: ${hex(abort.code, 8)}`);
      return;
    }
    guarded(() => device.receive(m));
    return;
  }
  if (cob === 0x080 && nmtState === NmtState.OPERATIONAL) {
    onSync(m);
    return;
  }
  guarded(() => device.receive(m));
});

function pdoReport(comm) {
  const e = eds.getEntry(comm);
  const m = eds.getEntry(comm + 0x200);
  if (!e || !m) return null;
  const mapping = [];
  for (let i = 1; i <= m[0].value; ++i) mapping.push(hex(m[i].value, 8));
  return { cob_id: hex(e[1].value, 8), transmission_type: e[2].value, mapping };
}
function writeReport() {
  const report = {
    node: id, nmt_state: nmtState,
    added_objects: added,
    resolution,
    heartbeat_producer_ms: device.getValue(0x1017),
    tpdo1: pdoReport(0x1800),
    theta_unwrapped_counts: stator.unwrapped,
    ...stats,
  };
  const tmp = `${opts.report}.tmp`;
  fs.writeFileSync(tmp, JSON.stringify(report, null, 1) + '\n');
  fs.renameSync(tmp, opts.report);
}

let lastTick = Date.now();
const reportTimer = setInterval(() => {
  const now = Date.now();
  const stall = now - lastTick - 1000;
  lastTick = now;
  if (stall > stats.max_event_loop_stall_ms) stats.max_event_loop_stall_ms = stall;
  if (stall > 100) trace(`event loop stalled ${stall} ms`);
  writeReport();
}, 1000);
function stop() {
  clearInterval(reportTimer);
  writeReport();
  device.stop();
  rig.stop();
  shaft.stop();
  process.exit(0);
}
process.on('SIGTERM', stop);
process.on('SIGINT', stop);

rig.start();
shaft.start();
setRigFilters();
shaft.setRxFilters([{ id: 0x102, mask: 0x7FF }]);
device.start();  // pre-operational: the boot-up above
writeReport();
process.stdout.write(`encoder.js: node ${hex(id, 2)} on ${opts.rig}, stator shaft on ${opts.shaft}, ` +
  `EDS ${opts.eds}${added.length ? ' (added ' + added.join(', ') + ')' : ''}\n`);
