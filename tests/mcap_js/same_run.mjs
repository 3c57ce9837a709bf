// Are two lockstep recordings of one scenario the same run? Compares, message by message in recording order,
// the payloads of the topics a deterministic loop must reproduce (ground truth, joint state, features, spot
// targets, target pose, joint command, directive), over the length the two recordings share: a recording goes on
// past DONE until deploy/demo stops it, so their tails differ in length, not in content.
//
//   node same_run.mjs A.mcap B.mcap
//
// Prints one line per topic ("N compared, identical" or the first message that differs); exit 1 if any differs
// or a topic is missing from either, 2 on bad usage. Reads with @mcap/core (nothing shared with common/mcap).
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
  const byTopic = new Map(TOPICS.map((t) => [t, []]));
  for await (const m of reader.readMessages()) {
    const list = byTopic.get(reader.channelsById.get(m.channelId).topic);
    if (list) list.push(m.data);
  }
  return byTopic;
}

const [a, b] = process.argv.slice(2);
if (!a || !b) {
  console.error("usage: node same_run.mjs A.mcap B.mcap");
  process.exit(2);
}
const [pa, pb] = [await payloads(a), await payloads(b)];
let failed = 0;
for (const topic of TOPICS) {
  const x = pa.get(topic), y = pb.get(topic);
  const n = Math.min(x.length, y.length);
  if (n === 0) {
    console.log(`${topic}: missing (${x.length} and ${y.length} messages)`);
    failed++;
    continue;
  }
  let first = -1;
  for (let i = 0; i < n && first < 0; i++) {
    if (x[i].length !== y[i].length || x[i].some((v, k) => v !== y[i][k])) first = i;
  }
  if (first >= 0) failed++;
  console.log(`${topic}: ${n} compared, ${first < 0 ? "identical" : `message ${first} differs`}`);
}
process.exit(failed > 0 ? 1 : 0);
