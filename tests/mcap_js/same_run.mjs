// Are two lockstep recordings of one scenario the same run? Compares the payloads of the topics a deterministic
// loop must reproduce (ground truth, joint state, features, spot targets, target pose, joint command, directive),
// message by message, each matched by its header tick (the n-th message of a tick with the n-th of the same tick),
// over the ticks the two recordings share: a recording goes on past DONE until deploy/demo stops it, so their
// tails differ in length, not in content; and a recorder on a loaded machine can lose samples (counted in its
// log), which leaves a tick in one recording only. Such ticks are counted and listed, not compared: a difference
// in a closed loop carries on into every later tick, so a few lost ones cannot hide it; more than 10 % of the
// compared count on a topic fails it, as a recording too holed to judge.
//
//   node same_run.mjs A.mcap B.mcap [--until TICK]
//
// --until: only the ticks before TICK are compared, e.g. the judge's end: what the services do as they are stopped
// (a supervisor that sees a service stop holds) depends on the order they were stopped in, not on the run.
//
// Prints one line per topic ("N compared, identical" or the first tick that differs, and the ticks only one of
// them has); exit 1 if any differs, is too holed, or a topic is missing from either, 2 on bad usage. Reads with @mcap/core (nothing shared with common/mcap).
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { McapIndexedReader } from "@mcap/core";

const require = createRequire(import.meta.url);
const fzstd = require("fzstd");

const TOPICS = ["hfv/ground_truth", "PSM1/measured_js", "hfv/features", "hfv/spot_targets", "PSM1/servo_cp",
                "PSM1/servo_jp", "hfv/directive"];

async function payloads(file) {
  const bytes = new Uint8Array(readFileSync(file));
  const readable = { size: async () => BigInt(bytes.length), read: async (o, n) => bytes.subarray(Number(o), Number(o + n)) };
  const reader = await McapIndexedReader.Initialize({
    readable,
    decompressHandlers: { zstd: (b, n) => fzstd.decompress(b, new Uint8Array(Number(n))) },
  });
  // topic -> Map("tick#n" -> payload), in recording order
  const byTopic = new Map(TOPICS.map((t) => [t, new Map()]));
  for await (const m of reader.readMessages()) {
    const list = byTopic.get(reader.channelsById.get(m.channelId).topic);
    if (!list) continue;
    // CDR: 4 bytes of encapsulation, then MsgHeader { int64 stamp_ns; uint64 tick; ... }, little-endian.
    const view = new DataView(m.data.buffer, m.data.byteOffset, m.data.byteLength);
    const tick = view.getBigUint64(12, true);
    let n = 0;
    while (list.has(`${tick}#${n}`)) n++;
    list.set(`${tick}#${n}`, { tick, data: m.data });
  }
  return byTopic;
}

const args = process.argv.slice(2);
let until = null;
const at = args.indexOf("--until");
if (at >= 0) {
  if (!/^[0-9]+$/.test(args[at + 1] ?? "")) {
    console.error("same_run.mjs: --until takes a tick number");
    process.exit(2);
  }
  until = BigInt(args[at + 1]);
  args.splice(at, 2);
}
const [a, b] = args;
if (!a || !b || args.length !== 2) {
  console.error("usage: node same_run.mjs A.mcap B.mcap [--until TICK]");
  process.exit(2);
}
const [pa, pb] = [await payloads(a), await payloads(b)];
let failed = 0;
const equal = (p, q) => p.length === q.length && p.every((v, k) => v === q[k]);
for (const topic of TOPICS) {
  const x = pa.get(topic), y = pb.get(topic);
  if (x.size === 0 || y.size === 0) {
    console.log(`${topic}: missing (${x.size} and ${y.size} messages)`);
    failed++;
    continue;
  }
  // The ticks both recordings span; beyond the shorter one's last tick nothing is judged.
  const last = (m) => [...m.values()].reduce((t, v) => (v.tick > t ? v.tick : t), 0n);
  let end = last(x) < last(y) ? last(x) : last(y);
  if (until !== null && until - 1n < end) end = until - 1n;
  let compared = 0, first = null;
  const onlyA = [], onlyB = [];
  for (const [key, v] of x) {
    if (v.tick > end) continue;
    const w = y.get(key);
    if (!w) { onlyA.push(v.tick); continue; }
    compared++;
    if (first === null && !equal(v.data, w.data)) first = v.tick;
  }
  for (const [key, w] of y) if (w.tick <= end && !x.has(key)) onlyB.push(w.tick);
  const holes = onlyA.length + onlyB.length;
  const holed = holes > 0.1 * compared;
  if (first !== null || holed || compared === 0) failed++;
  const shown = (l) => l.slice(0, 4).join(",") + (l.length > 4 ? ",..." : "");
  const gaps = holes === 0 ? "" : `; ticks in one only: ${onlyA.length} in A (${shown(onlyA)}), ${onlyB.length} in B ` +
    `(${shown(onlyB)})${holed ? ", too many to judge" : ""}`;
  console.log(`${topic}: ${compared} compared, ${first === null ? "identical" : `tick ${first} differs`}${gaps}`);
}
process.exit(failed > 0 ? 1 : 0);
