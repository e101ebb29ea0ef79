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
// What node-canopen 6.2.1 lacks, handled here and not in rigdrived (docs/interop.md):
//   * no boot-up frame: sent by this harness when the stack enters pre-operational from
//     initialising (power-on, NMT reset node / reset communication);
//   * no $NODEID expansion in an EDS: the EDS is preprocessed into a temporary copy;
//   * a wrong-size expedited (or size-indicated segmented) download of a numeric object throws
//     inside the stack and kills the process: such requests are answered here with the CiA 301
//     abort 0x06070012 / 0x06070013 and never reach it;
//   * transmission type 0xFF is ignored (no event drives it): not needed, rigdrived maps every
//     PDO with type 1; the report lists each PDO's type so a test sees one left at 0xFF;
//   * without 0x1200 in the EDS it serves no SDO, without 0x1005 it answers no SYNC: both are
//     added to the dictionary when the EDS lacks them (the default SDO server, SYNC 0x080;
//     the shipped EDS files have 0x1005, not 0x1200).
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');
const { Device, Eds, NmtState } = require('canopen');
const can = require('socketcan');

function fail(msg) {
  process.stderr.write(`drive.js: ${msg}\n`);
  process.exit(2);
}

// ---- arguments ----
const opts = { rig: '', shaft: '', eds: '', report: '', node: 0x10, shaftWaitMs: 8 };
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

// ---- EDS: $NODEID expanded (CiA 306 §4.6: "$NODEID+0x200", "0x200+$NODEID") ----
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
// Diagnostics in drive.log: SDO traffic and how late frames are handled (kernel rx stamp to now).
const t0 = Date.now();
function trace(what) {
  process.stderr.write(`drive.js: +${((Date.now() - t0) / 1000).toFixed(3)} s ${what}\n`);
}
function lagMs(m) {
  if (m.ts_sec === undefined) return 0;
  return Date.now() - (m.ts_sec * 1000 + m.ts_usec / 1000);
}

// Kernel filters, as a drive's CAN controller has them: on the rig bus only NMT, SYNC, the RPDO
// (its COB-ID as mapped when the node starts) and the SDO requests; on the shaft bus 0x101.
// Every other frame would cost the JS event loop time it does not have under TCG.
function setRigFilters() {
  const ids = [0x000, 0x080, 0x600 + id, 0x200 + id];
  const rpdo = eds.getEntry(0x1400) && eds.getEntry(0x1400)[1].value;
  if (rpdo !== undefined && (rpdo >>> 31) === 0) ids.push(rpdo & 0x7FF);
  rig.setRxFilters(ids.map((i) => ({ id: i, mask: 0x7FF })));
}

// ---- the report the test reads ----
const stats = {
  boot_ups_sent: 0, syncs: 0, syncs_with_fresh_shaft: 0, rpdos: 0, rpdos_enabled: 0,
  shaft_states: 0, shaft_torques_sent: 0, sdo_requests: 0, sdo_downloads: [],
  max_rx_lag_ms: 0, frames_late_20ms: 0, max_event_loop_stall_ms: 0,
  guarded_aborts: [], exceptions: [], max_abs_torque_permille: 0,
};
const hex = (v, w) => '0x' + (v >>> 0).toString(16).toUpperCase().padStart(w, '0');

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
  send(shaft, 0x100, f);
  ++stats.shaft_torques_sent;
}

// ---- boot-up (node-canopen sends none; CiA 301 §7.2.8.3.1, figure 50) ----
let nmtState = NmtState.INITIALIZING;
device.nmt.addListener('changeState', (s) => {
  if (s === NmtState.PRE_OPERATIONAL && nmtState === NmtState.INITIALIZING) {
    state = St.SOD;  // the drive restarts its CiA 402 machine with the node
    send(rig, 0x700 + id, Buffer.from([0x00]));
    ++stats.boot_ups_sent;
  }
  if (s === NmtState.OPERATIONAL) setRigFilters();
  if (s !== NmtState.OPERATIONAL && nmtState === NmtState.OPERATIONAL) {
    state = state === St.FAULT ? St.FAULT : St.SOD;  // no more RPDOs: torque off
    applyTorque();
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

// ---- SYNC: the TPDOs carry the rotor sample the simulator publishes for this SYNC ----
// The simulator sends 0x101 after it has handled the SYNC, so the sample of SYNC k is the first
// 0x101 whose kernel receive stamp is later than that of SYNC k (both sockets stamp with the same
// clock). node's event loop is slow under TCG: a timer can fire before an I/O callback that is
// already due, so the give-up path goes through setImmediate (after the poll phase).
const stampUs = (m) => (m.ts_sec === undefined ? Date.now() * 1000 : m.ts_sec * 1e6 + m.ts_usec);
let pending = null;  // { m, ts, timer }
let rotor = { alpha: 0, alphaDot: 0, ts: -Infinity };
function releaseSync(fresh) {
  if (!pending) return;
  clearTimeout(pending.timer);
  const m = pending.m;
  pending = null;
  if (fresh) ++stats.syncs_with_fresh_shaft;
  device.setValue(0x6064, rotor.alpha);
  device.setValue(0x606C, rotor.alphaDot);
  device.setValue(0x6041, kStatusword[state] | 0x0200);
  device.setValue(0x6077, appliedPermille);
  device.setValue(0x6061, device.getValue(0x6060));
  guarded(() => device.receive(m));
}
function onSync(m) {
  ++stats.syncs;
  releaseSync(false);  // a SYNC still waiting: answer it with the last sample
  pending = { m, ts: stampUs(m), timer: null };
  if (rotor.ts >= pending.ts) {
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
  if (m.id !== 0x101 || m.data.length !== 8) return;
  rotor = { alpha: m.data.readInt32LE(0), alphaDot: m.data.readInt32LE(4), ts: stampUs(m) };
  ++stats.shaft_states;
  if (pending && rotor.ts >= pending.ts) releaseSync(true);
});

function guarded(fn) {
  try {
    fn();
  } catch (e) {
    // Counted and reported: the test requires none (each would be a gap of the harness).
    stats.exceptions.push(String(e && e.stack || e).split('\n')[0]);
    process.stderr.write(`drive.js: exception in node-canopen: ${e && e.stack || e}\n`);
  }
}

rig.addListener('onMessage', (m) => {
  if (m.ext || m.rtr) return;
  const cob = m.id;
  const lag = lagMs(m);
  stats.max_rx_lag_ms = Math.max(stats.max_rx_lag_ms, lag);
  if (lag > 20) ++stats.frames_late_20ms;
  if (cob === 0x600 + id) trace(`sdo rx ${m.data.toString('hex')} (${lag.toFixed(1)} ms after rx)`);
  if (cob === 0x600 + id) {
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
  const rpdoCob = device.getValueArray(0x1400, 1);
  if (nmtState === NmtState.OPERATIONAL && (rpdoCob >>> 31) === 0 && cob === (rpdoCob & 0x7FF)) {
    ++stats.rpdos;
    cia402(device.getValue(0x6040));
    if (state === St.OE) ++stats.rpdos_enabled;
    applyTorque();
  }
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
    node: id, nmt_state: nmtState, cia402_state: state,
    added_objects: added,
    modes_of_operation: device.getValue(0x6060),
    interpolation_period: [device.getValueArray(0x60C2, 1), device.getValueArray(0x60C2, 2)],
    heartbeat_producer_ms: device.getValue(0x1017),
    rpdo1: pdoReport(0x1400), tpdo1: pdoReport(0x1800), tpdo2: pdoReport(0x1801),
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
shaft.setRxFilters([{ id: 0x101, mask: 0x7FF }]);
device.start();  // pre-operational: the boot-up above
writeReport();
process.stdout.write(`drive.js: node ${hex(id, 2)} on ${opts.rig}, motor shaft on ${opts.shaft}, ` +
  `EDS ${opts.eds}${added.length ? ' (added ' + added.join(', ') + ')' : ''}\n`);
