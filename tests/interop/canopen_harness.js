// What the interop harnesses (drive.js, encoder.js) share: a rig node played by an independent
// CANopen stack, the npm package `canopen` (node-canopen 6.2.1: CiA 301 device from an EDS, SDO
// server, PDOs, NMT, heartbeat) over the npm package `socketcan`, on the rig bus and the motor
// shaft bus (docs/interop.md, docs/can-protocol.md "The motor shaft"). Each harness keeps only its
// device profile; the command line, the buses, the SYNC pairing with the shaft sample, the report
// and the workarounds for what node-canopen lacks are here, once, so that a fix reaches both:
//   * no boot-up frame: sent here when the stack enters pre-operational from initialising
//     (power-on, NMT reset node / reset communication);
//   * no $NODEID expansion in an EDS: the EDS is preprocessed into a temporary copy;
//   * a wrong-size expedited (or size-indicated segmented) download of a numeric object throws
//     inside the stack and kills the process: such requests are answered here with the CiA 301
//     abort 0x06070012 / 0x06070013 and never reach it;
//   * without 0x1200 in the EDS it serves no SDO, without 0x1005 it answers no SYNC: both are
//     added to the dictionary when the EDS lacks them (the default SDO server, SYNC 0x080;
//     the shipped EDS files have 0x1005, not 0x1200).
// None of this belongs in rigdrived: it must work against the stack as it is.
//
// Use, in this order (parseArgs and loadEds exit 2 on an error, before any socket is opened):
//   const opts = parseArgs('drive.js', 0x10);
//   const { eds, added } = loadEds('drive.js', opts);
//   const node = new HarnessNode({ name: 'drive.js', opts, eds, added, stats, shaftId: 0x101,
//     shaftLabel: 'motor shaft', hooks: { answerSync, report, ... } });
//   node.start();
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');
const { Device, Eds, NmtState } = require('canopen');
const can = require('socketcan');

const hex = (v, w) => '0x' + (v >>> 0).toString(16).toUpperCase().padStart(w, '0');
// Kernel receive stamp in µs (both buses' sockets stamp with the same clock).
const stampUs = (m) => (m.ts_sec === undefined ? Date.now() * 1000 : m.ts_sec * 1e6 + m.ts_usec);

function fail(name, msg) {
  process.stderr.write(`${name}: ${msg}\n`);
  process.exit(2);
}

// ---- arguments: --rig IF --shaft IF --eds FILE --report FILE [--node N] [--shaft-wait-ms MS] ----
function parseArgs(name, defaultNode) {
  const opts = { rig: '', shaft: '', eds: '', report: '', node: defaultNode, shaftWaitMs: 8 };
  const argv = process.argv.slice(2);
  for (let i = 0; i < argv.length; ++i) {
    const a = argv[i];
    const v = argv[i + 1];
    if (v === undefined) fail(name, `${a}: missing value`);
    ++i;
    if (a === '--rig') opts.rig = v;
    else if (a === '--shaft') opts.shaft = v;
    else if (a === '--eds') opts.eds = v;
    else if (a === '--report') opts.report = v;
    else if (a === '--node' || a === '--shaft-wait-ms') {
      const n = Number(v);
      if (!Number.isInteger(n)) fail(name, `${a}: '${v}' is not an integer`);
      if (a === '--node') {
        if (n < 1 || n > 127) fail(name, `--node: ${n} is not in 1..127`);
        opts.node = n;
      } else {
        if (n < 0 || n > 100) fail(name, `--shaft-wait-ms: ${n} is not in 0..100`);
        opts.shaftWaitMs = n;
      }
    } else {
      fail(name,
        `unknown option '${a}' (--rig, --shaft, --eds, --report, --node, --shaft-wait-ms)`);
    }
  }
  for (const k of ['rig', 'shaft', 'eds', 'report']) if (!opts[k]) fail(name, `--${k} is required`);
  return opts;
}

// ---- EDS: $NODEID expanded (CiA 306 §4.6: "$NODEID+0x200", "0x200+$NODEID") ----
function expandNodeId(name, text, file, id) {
  return text.replace(/^(\s*(?:DefaultValue|ParameterValue|LowLimit|HighLimit)\s*=\s*)(.*?)\s*$/gim,
    (line, key, value) => {
      if (!/\$NODEID/i.test(value)) return line;
      let sum = 0;
      for (const term of value.split('+').map((t) => t.trim())) {
        if (/^\$NODEID$/i.test(term)) sum += id;
        else {
          const n = Number(term);
          if (term === '' || !Number.isFinite(n)) fail(name, `${file}: cannot expand '${value}'`);
          sum += n;
        }
      }
      return `${key}0x${sum.toString(16).toUpperCase()}`;
    });
}
// The dictionary from opts.eds with $NODEID expanded and 0x1200 / 0x1005 added when missing;
// `added` lists what was added (the report and the start-up line show it).
function loadEds(name, opts) {
  const id = opts.node;
  let edsText;
  try {
    edsText = fs.readFileSync(opts.eds, 'utf8');
  } catch (e) {
    fail(name, `--eds: ${e.message}`);
  }
  const expandedPath = path.join(os.tmpdir(), `rigdrive-interop-${process.pid}.eds`);
  fs.writeFileSync(expandedPath, expandNodeId(name, edsText, opts.eds, id));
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
  return { eds, added };
}

// ---- SDO guard (node-canopen crashes on a wrong-size download) ----
// Sizes of the numeric types (CiA 301 table 44); the others (strings, domains) take any length.
const kTypeSize = {
  0x01: 1, 0x02: 1, 0x03: 2, 0x04: 4, 0x05: 1, 0x06: 2, 0x07: 4, 0x08: 4, 0x10: 3, 0x11: 8,
  0x12: 5, 0x13: 6, 0x14: 7, 0x15: 8, 0x16: 3, 0x18: 5, 0x19: 6, 0x1A: 7, 0x1B: 8,
};
// For an SDO request `data`: null if the stack may have it, else the abort to answer with
// ({ index, sub, code }). Logs each checked download in `downloads` (the report's sdo_downloads).
function guardSdo(eds, data, downloads) {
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
  downloads.push(`${hex(index, 4)}sub${sub}=` +
    (expedited ? hex(data.readUIntLE(4, Math.min(n, 4) || 1), 2 * Math.min(n, 4)) : `${n} bytes`));
  if (n === size) return null;
  return { index, sub, code: n > size ? 0x06070012 : 0x06070013 };
}

// ---- SYNC: the TPDOs carry the shaft sample the simulator publishes for this SYNC ----
// The simulator sends its sample (0x101, 0x102) after it has handled the SYNC, so the sample of
// SYNC k is the first one whose kernel receive stamp is later than that of SYNC k. node's event
// loop is slow under TCG: a timer can fire before an I/O callback that is already due, so the
// give-up path goes through setImmediate (after the poll phase).
class SyncPairing {
  // answer(m, fresh): set the TPDOs' objects and pass the SYNC m to the stack; fresh when the
  // sample is the one of this SYNC, not the last one before it.
  constructor(waitMs, answer) {
    this.waitMs = waitMs;
    this.answer = answer;
    this.pending = null;  // { m, ts, timer }
    this.sampleTs = -Infinity;
  }
  sync(m) {
    this.release(false);  // a SYNC still waiting: answer it with the last sample
    const mine = { m, ts: stampUs(m), timer: null };
    this.pending = mine;
    if (this.sampleTs >= mine.ts) {
      this.release(true);
      return;
    }
    // The wait ends waitMs after the SYNC's receive stamp (not after this handler ran): a late
    // handler waits less. rigdrived collects the PDOs for half a period (10 ms at 20 ms).
    const delay = Math.max(0, mine.ts / 1000 + this.waitMs - Date.now());
    mine.timer = setTimeout(() => setImmediate(() => {
      if (this.pending === mine) this.release(false);
    }), delay);
  }
  // A shaft sample arrived (the harness has already stored it).
  sample(m) {
    this.sampleTs = stampUs(m);
    if (this.pending && this.sampleTs >= this.pending.ts) this.release(true);
  }
  release(fresh) {
    if (!this.pending) return;
    clearTimeout(this.pending.timer);
    const m = this.pending.m;
    this.pending = null;
    this.answer(m, fresh);
  }
}

// The report fields this module counts; the harness's stats object has them, in its own order.
const kSharedStats = ['boot_ups_sent', 'syncs', 'sdo_requests', 'sdo_downloads', 'max_rx_lag_ms',
  'frames_late_20ms', 'max_event_loop_stall_ms', 'guarded_aborts', 'exceptions'];

// ---- the node: device, buses, NMT, SDO guard, SYNC pairing, report ----
// Hooks (all but answerSync and report optional):
//   answerSync(m, fresh)  a SYNC in operational, paired with its shaft sample (SyncPairing);
//   report()              the report object (written every second and on SIGTERM / SIGINT);
//   onNmtState(s, prev)   each NMT state change, before the boot-up frame and nmtState change;
//   afterReceive(m)       any other rig frame, after the stack has had it;
//   rigFilterIds()        rig COB-IDs to receive besides NMT, SYNC and the SDO requests.
class HarnessNode {
  constructor({ name, opts, eds, added, stats, shaftId, shaftLabel, hooks }) {
    for (const k of kSharedStats) if (!(k in stats)) throw new Error(`stats lacks ${k}`);
    this.name = name;
    this.opts = opts;
    this.id = opts.node;
    this.eds = eds;
    this.added = added;
    this.stats = stats;
    this.shaftId = shaftId;
    this.shaftLabel = shaftLabel;
    this.hooks = { onNmtState() {}, afterReceive() {}, rigFilterIds: () => [], ...hooks };
    this.nmtState = NmtState.INITIALIZING;
    this.t0 = Date.now();
    this.reportTimer = null;
    this.sync = new SyncPairing(opts.shaftWaitMs, (m, fresh) => this.hooks.answerSync(m, fresh));

    this.rig = can.createRawChannel(opts.rig, true);
    this.shaft = can.createRawChannel(opts.shaft, true);
    this.device = new Device({ eds, id: this.id, loopback: false });
    this.device.addListener('message', (m) => {
      if (m.id === 0x580 + this.id) this.trace(`sdo tx ${m.data.toString('hex')}`);
      this.sendRig(m.id, m.data);
    });
    this.device.nmt.addListener('changeState', (s) => this.onNmtState(s));
    this.rig.addListener('onMessage', (m) => this.onRigFrame(m));
  }

  sendRig(cobId, data) { this.rig.send({ id: cobId, ext: false, rtr: false, data }); }
  sendShaft(cobId, data) { this.shaft.send({ id: cobId, ext: false, rtr: false, data }); }

  // Diagnostics on stderr (drive.log, encoder.log): SDO traffic and how late frames are handled.
  trace(what) {
    const s = ((Date.now() - this.t0) / 1000).toFixed(3);
    process.stderr.write(`${this.name}: +${s} s ${what}\n`);
  }

  guarded(fn) {
    try {
      fn();
    } catch (e) {
      // Counted and reported: a test requires none (each would be a gap of the harness).
      this.stats.exceptions.push(String(e && e.stack || e).split('\n')[0]);
      process.stderr.write(`${this.name}: exception in node-canopen: ${e && e.stack || e}\n`);
    }
  }
  receive(m) { this.guarded(() => this.device.receive(m)); }

  // Kernel filters, as a device's CAN controller has them: on the rig bus only NMT, SYNC, the SDO
  // requests and what the harness adds (a drive's RPDO); on the shaft bus its sample. Every other
  // frame would cost the JS event loop time it does not have under TCG.
  setRigFilters() {
    const ids = [0x000, 0x080, 0x600 + this.id, ...this.hooks.rigFilterIds()];
    this.rig.setRxFilters(ids.map((i) => ({ id: i, mask: 0x7FF })));
  }

  // A shaft sample arrived: a SYNC waiting for it is answered now.
  sampled(m) { this.sync.sample(m); }

  // ---- boot-up (node-canopen sends none; CiA 301 §7.2.8.3.1, figure 50) ----
  onNmtState(s) {
    const prev = this.nmtState;
    this.hooks.onNmtState(s, prev);
    if (s === NmtState.PRE_OPERATIONAL && prev === NmtState.INITIALIZING) {
      this.sendRig(0x700 + this.id, Buffer.from([0x00]));
      ++this.stats.boot_ups_sent;
    }
    this.nmtState = s;
  }

  onRigFrame(m) {
    if (m.ext || m.rtr) return;
    const cob = m.id;
    const lag = m.ts_sec === undefined ? 0 : Date.now() - (m.ts_sec * 1000 + m.ts_usec / 1000);
    this.stats.max_rx_lag_ms = Math.max(this.stats.max_rx_lag_ms, lag);
    if (lag > 20) ++this.stats.frames_late_20ms;
    if (cob === 0x600 + this.id) {
      this.trace(`sdo rx ${m.data.toString('hex')} (${lag.toFixed(1)} ms after rx)`);
      ++this.stats.sdo_requests;
      const abort = guardSdo(this.eds, m.data, this.stats.sdo_downloads);
      if (abort) this.sendAbort(abort);
      else this.receive(m);
      return;
    }
    if (cob === 0x080 && this.nmtState === NmtState.OPERATIONAL) {
      ++this.stats.syncs;
      this.sync.sync(m);
      return;
    }
    this.receive(m);
    this.hooks.afterReceive(m);
  }

  sendAbort({ index, sub, code }) {
    const f = Buffer.alloc(8);
    f.writeUInt8(0x80, 0);
    f.writeUInt16LE(index, 1);
    f.writeUInt8(sub, 3);
    f.writeUInt32LE(code, 4);
    this.sendRig(0x580 + this.id, f);
    this.stats.guarded_aborts.push(`${hex(index, 4)}sub${sub}: ${hex(code, 8)}`);
  }

  // A PDO as the report shows it: COB-ID, transmission type, mapping (comm = 0x1400, 0x1800, ...).
  pdoReport(comm) {
    const e = this.eds.getEntry(comm);
    const m = this.eds.getEntry(comm + 0x200);
    if (!e || !m) return null;
    const mapping = [];
    for (let i = 1; i <= m[0].value; ++i) mapping.push(hex(m[i].value, 8));
    return { cob_id: hex(e[1].value, 8), transmission_type: e[2].value, mapping };
  }

  // Through a temporary file and a rename: a test reading it never sees half a report.
  writeReport() {
    const tmp = `${this.opts.report}.tmp`;
    fs.writeFileSync(tmp, JSON.stringify(this.hooks.report(), null, 1) + '\n');
    fs.renameSync(tmp, this.opts.report);
  }

  stop() {
    clearInterval(this.reportTimer);
    this.writeReport();
    this.device.stop();
    this.rig.stop();
    this.shaft.stop();
    process.exit(0);
  }

  // The report every second, which also measures how long the event loop stalls.
  start() {
    let lastTick = Date.now();
    this.reportTimer = setInterval(() => {
      const now = Date.now();
      const stall = now - lastTick - 1000;
      lastTick = now;
      if (stall > this.stats.max_event_loop_stall_ms) this.stats.max_event_loop_stall_ms = stall;
      if (stall > 100) this.trace(`event loop stalled ${stall} ms`);
      this.writeReport();
    }, 1000);
    process.on('SIGTERM', () => this.stop());
    process.on('SIGINT', () => this.stop());

    this.rig.start();
    this.shaft.start();
    this.setRigFilters();
    this.shaft.setRxFilters([{ id: this.shaftId, mask: 0x7FF }]);
    this.device.start();  // pre-operational: the boot-up above
    this.writeReport();
    const { opts, added } = this;
    process.stdout.write(`${this.name}: node ${hex(this.id, 2)} on ${opts.rig}, ` +
      `${this.shaftLabel} on ${opts.shaft}, ` +
      `EDS ${opts.eds}${added.length ? ' (added ' + added.join(', ') + ')' : ''}\n`);
  }
}

module.exports = { parseArgs, loadEds, fail, HarnessNode };
