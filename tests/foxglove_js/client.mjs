// hfv-foxglove seen by Foxglove's own client library (@foxglove/ws-protocol) and CDR deserialiser
// (@foxglove/omgidl-serialization), checked against the run's recording (read with @mcap/core). Nothing here
// shares code with hfv.
//
//   node client.mjs collect --url ws://127.0.0.1:PORT --out FILE [--until-tick N] [--seconds S] [--topics a,b]
//       connects, checks serverInfo and the advertised channels, subscribes to every channel, sets the image
//       and scene rates, unsubscribes from one channel for a while and subscribes again, and keeps what arrives until a
//       clock tick >= N (or S seconds); writes it to FILE (v8 serialisation). --topics: subscribe to these
//       channels only (for measurements; compare expects every channel).
//   node client.mjs compare --in FILE --mcap RUN.mcap
//       every hfv message that arrived after the run's first tick is in the recording, byte for byte, on its
//       topic; decoded with the advertised schema it equals the recording's sample decoded with the recording's
//       schema; message timestamps are header.stamp_ns; time frames are the clock's stamps; the RawImage
//       frames equal the CDR frames of the same stamp pixel for pixel; the scene's arm tip and the R -> T
//       transform agree with the true tool pose of that tick (hfv/ground_truth) within 0.1 mm; the landmark
//       spheres take the colours that the recorded landmark colours give at that time; the E -> C transform and
//       the endoscope's camera end are the recorded ECM/measured_cp.
// Prints "ok"/"FAIL" per check and ends with "N passed, N failed"; exit 1 on any failure.
import { readFileSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";
import v8 from "node:v8";
import { McapStreamReader } from "@mcap/core";

const require = createRequire(import.meta.url);
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parseIDL } = require("@foxglove/omgidl-parser");
const { MessageReader } = require("@foxglove/omgidl-serialization");
const fzstd = require("fzstd");
const WebSocket = require("ws");

// Ticks in a row with nothing under an unsubscribed id before subscribing to the channel again.
const QUIET_TICKS = 60;
const args = process.argv.slice(2);
const mode = args[0];
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};

/// The vector v rotated by the unit quaternion q (both {x, y, z[, w]}), as [x, y, z].
function rotate(q, v) {
  const uv = [q.y * v.z - q.z * v.y, q.z * v.x - q.x * v.z, q.x * v.y - q.y * v.x];
  const uuv = [q.y * uv[2] - q.z * uv[1], q.z * uv[0] - q.x * uv[2], q.x * uv[1] - q.y * uv[0]];
  return [v.x + 2 * (q.w * uv[0] + uuv[0]), v.y + 2 * (q.w * uv[1] + uuv[1]), v.z + 2 * (q.w * uv[2] + uuv[2])];
}

let passed = 0;
let failed = 0;
function check(name, ok, detail = "") {
  if (ok) passed++;
  else failed++;
  console.log(`${ok ? "ok  " : "FAIL"}  ${name}${detail ? ": " + detail : ""}`);
}
function finish() {
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed === 0 ? 0 : 1);
}

// Every topic of the table (common/dds/topics.hpp, dds::AllTopics), hfv/operator and the ECM topics included.
const HFV_TOPIC_COUNT = 25;
const FOX_TOPICS = ["foxglove/image", "foxglove/scene", "foxglove/tf"];
const KEEP_IMAGES = 6;  // frames kept per image channel (each is about 1 MB)

async function collect() {
  const url = opt("--url");
  const out = opt("--out");
  const untilTick = BigInt(opt("--until-tick", "600"));
  const seconds = Number(opt("--seconds", "60"));
  const only = opt("--topics", "") ? new Set(opt("--topics").split(",")) : null;  // default: every channel
  const client = new FoxgloveClient({ ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
  const got = { serverInfo: null, channels: [], messages: [], times: [], parameters: [], statuses: [], unsubscribed: null };
  const channelsById = new Map();
  const subscriptions = new Map();  // subscription id -> channel
  let clockReader = null;
  let imageCounts = new Map();
  let done;
  const finished = new Promise((resolve) => (done = resolve));
  const timer = setTimeout(() => done("time limit"), seconds * 1000);
  let heartbeatChannel = null;
  let heartbeatSub = null;
  let heartbeatsBefore = 0;

  client.on("open", () => console.log(`collect: connected to ${url}`));
  client.on("error", (e) => console.log(`collect: error ${e?.message ?? e}`));
  client.on("serverInfo", (info) => (got.serverInfo = info));
  client.on("status", (s) => got.statuses.push(s));
  client.on("parameterValues", (p) => got.parameters.push(p));
  client.on("time", (t) => got.times.push(t.timestamp));
  client.on("advertise", (channels) => {
    for (const c of channels) {
      got.channels.push(c);
      channelsById.set(c.id, c);
      if (c.topic === "hfv/clock") clockReader = new MessageReader(c.schemaName, parseIDL(c.schema));
      if (only && !only.has(c.topic)) continue;
      const sub = client.subscribe(c.id);
      subscriptions.set(sub, c);
      if (c.topic === "hfv/heartbeat") {
        heartbeatChannel = c;
        heartbeatSub = sub;
      }
    }
    // Faster than the defaults (5 and 10 a second), so that a short run at many times real time still gives
    // enough frames and scene updates to compare.
    client.setParameters([{ name: "image_rate_hz", value: 10 }, { name: "scene_rate_hz", value: 30 }], "set-rate");
    client.getParameters(["image_rate_hz", "scene_rate_hz"], "get-rates");
    console.log(`collect: subscribed to ${subscriptions.size} of ${channels.length} channels`);
  });
  // Subscribes to the heartbeat channel again under a new id once QUIET_TICKS clock ticks in a row arrived with
  // nothing under the old id: the gap is counted in the run's own ticks, so a slow machine (a longer backlog of
  // frames sent before the server read the unsubscribe) shifts it but cannot shorten it.
  const resubscribe = () => {
    const u = got.unsubscribed;
    u.resubscribedAt = got.messages.length;
    const sub = client.subscribe(heartbeatChannel.id);
    subscriptions.set(sub, heartbeatChannel);
    u.newId = sub;
  };
  client.on("message", (m) => {
    const c = subscriptions.get(m.subscriptionId);
    const u = got.unsubscribed;
    if (!c) {
      // The old heartbeat subscription: frames the server sent before it read the unsubscribe.
      const retired = u !== null && m.subscriptionId === u.oldId;
      got.messages.push({ topic: retired ? "?retired-subscription" : "?unknown-subscription", subscriptionId: m.subscriptionId });
      if (retired) {
        u.quietFrom = got.messages.length;
        u.quietTicks = 0;
      }
      return;
    }
    const data = new Uint8Array(m.data.buffer, m.data.byteOffset, m.data.byteLength).slice();
    const image = c.topic === "ECM/image_raw" || c.topic === "foxglove/image";
    const n = (imageCounts.get(c.topic) ?? 0) + 1;
    if (image) imageCounts.set(c.topic, n);
    got.messages.push({ topic: c.topic, timestamp: m.timestamp, data: image && n > KEEP_IMAGES ? null : data });
    if (c === heartbeatChannel && u === null && ++heartbeatsBefore === 20) {
      client.unsubscribe(heartbeatSub);
      subscriptions.delete(heartbeatSub);
      got.unsubscribed = { at: got.messages.length, oldId: heartbeatSub, quietFrom: got.messages.length, quietTicks: 0 };
    }
    if (c.topic === "hfv/clock" && u !== null && u.resubscribedAt === undefined && ++u.quietTicks >= QUIET_TICKS) {
      resubscribe();
    }
    if (c.topic === "hfv/clock" && clockReader) {
      const tick = BigInt(clockReader.readMessage(data).header.tick);
      if (tick >= untilTick) done(`tick ${tick}`);
    }
  });
  // Frames of the old heartbeat subscription still on their way when the unsubscribe went out arrive under an
  // id no longer in `subscriptions`: kept as "?retired-subscription"; any other id is unknown.
  const why = await finished;
  clearTimeout(timer);
  client.close();
  console.log(`collect: stopped (${why}); ${got.messages.length} messages, ${got.times.length} time frames`);
  writeFileSync(out, v8.serialize(got));
  process.exit(0);
}

function readRecording(path) {
  const bytes = new Uint8Array(readFileSync(path));
  const reader = new McapStreamReader({
    validateCrcs: true,
    decompressHandlers: { zstd: (b, size) => fzstd.decompress(b, new Uint8Array(Number(size))) },
  });
  reader.append(bytes);
  const schemas = new Map();
  const channels = new Map();
  const byTopic = new Map();
  for (let r; (r = reader.nextRecord()); ) {
    if (r.type === "Schema") schemas.set(r.id, r);
    else if (r.type === "Channel") channels.set(r.id, r);
    else if (r.type === "Message") {
      const c = channels.get(r.channelId);
      if (!byTopic.has(c.topic)) byTopic.set(c.topic, []);
      byTopic.get(c.topic).push(r);
    }
  }
  return { schemas, channels, byTopic };
}

const hex = (u8) => Buffer.from(u8).toString("hex");
function sameValue(a, b) {
  if (typeof a === "bigint" || typeof b === "bigint") return BigInt(a) === BigInt(b);
  if (ArrayBuffer.isView(a) && ArrayBuffer.isView(b)) return Buffer.compare(Buffer.from(a.buffer, a.byteOffset, a.byteLength), Buffer.from(b.buffer, b.byteOffset, b.byteLength)) === 0;
  if (Array.isArray(a) && Array.isArray(b)) return a.length === b.length && a.every((x, i) => sameValue(x, b[i]));
  if (a && b && typeof a === "object" && typeof b === "object") {
    const ka = Object.keys(a), kb = Object.keys(b);
    return ka.length === kb.length && ka.every((k) => sameValue(a[k], b[k]));
  }
  return Object.is(a, b);
}

function compare() {
  const got = v8.deserialize(readFileSync(opt("--in")));
  const rec = readRecording(opt("--mcap"));
  const recSchemaByType = new Map();
  for (const c of rec.channels.values()) {
    const s = rec.schemas.get(c.schemaId);
    if (s && s.encoding === "omgidl") recSchemaByType.set(s.name, new TextDecoder().decode(s.data));
  }

  // serverInfo and advertise.
  const info = got.serverInfo;
  check("serverInfo: name and the time and parameters capabilities", info?.name === "hfv-foxglove" &&
        info.capabilities.includes("time") && info.capabilities.includes("parameters"),
        JSON.stringify(info?.capabilities));
  const hfvChannels = got.channels.filter((c) => c.encoding === "cdr");
  const foxChannels = got.channels.filter((c) => c.encoding === "json");
  check(`advertise: ${HFV_TOPIC_COUNT} hfv topics as cdr/omgidl, and the three Foxglove channels as json`,
        hfvChannels.length === HFV_TOPIC_COUNT && hfvChannels.every((c) => c.schemaEncoding === "omgidl") &&
        FOX_TOPICS.every((t) => foxChannels.some((c) => c.topic === t && c.schemaEncoding === "jsonschema")),
        `${hfvChannels.length} cdr, ${foxChannels.map((c) => c.topic + ":" + c.schemaName).join(" ")}`);
  const schemaMismatch = hfvChannels.filter((c) => recSchemaByType.has(c.schemaName) && recSchemaByType.get(c.schemaName) !== c.schema);
  check("every advertised omgidl schema equals the recording's schema of that type", schemaMismatch.length === 0 &&
        hfvChannels.filter((c) => recSchemaByType.has(c.schemaName)).length >= 15,
        schemaMismatch.map((c) => c.topic).join(" "));

  // Decoders from the advertised schemas, and from the recording's.
  const readers = new Map();
  for (const c of hfvChannels) readers.set(c.topic, new MessageReader(c.schemaName, parseIDL(c.schema)));
  const recReaders = new Map();
  for (const c of rec.channels.values()) {
    const s = rec.schemas.get(c.schemaId);
    if (s?.encoding === "omgidl") recReaders.set(c.topic, new MessageReader(s.name, parseIDL(new TextDecoder().decode(s.data))));
  }

  // The run's first tick, as the client saw it.
  const firstClock = got.messages.findIndex((m) => m.topic === "hfv/clock");
  check("the client saw the run's clock", firstClock >= 0);
  check("no message arrived under a subscription id the client did not hold",
        !got.messages.some((m) => m.topic === "?unknown-subscription"));

  // Every hfv message after the first tick is in the recording, byte for byte, decoded equally.
  const recorded = new Map();  // topic -> Map(hex -> record)
  for (const [topic, list] of rec.byTopic) {
    const m = new Map();
    for (const r of list) m.set(hex(r.data), r);
    recorded.set(topic, m);
  }
  const perTopic = new Map();
  let stampMismatch = 0;
  for (let i = Math.max(0, firstClock); i < got.messages.length; i++) {
    const m = got.messages[i];
    if (!readers.has(m.topic) || m.data === null) continue;
    const t = perTopic.get(m.topic) ?? { n: 0, found: 0, decodedSame: 0, own: 0 };
    perTopic.set(m.topic, t);
    t.n++;
    const d = readers.get(m.topic).readMessage(m.data);
    if (BigInt(d.header.stamp_ns) >= 0n && BigInt(d.header.stamp_ns) !== m.timestamp) stampMismatch++;
    if (m.topic === "hfv/heartbeat" && String.fromCharCode(...d.service.filter((x) => x !== 0)).startsWith("record")) {
      t.own++;  // hfv-record leaves its own heartbeat out of its file
      continue;
    }
    if (m.topic === "ECM/image_raw") continue;  // snapshots only in the recording: checked against RawImage below
    const r = recorded.get(m.topic)?.get(hex(m.data));
    if (!r) continue;
    t.found++;
    if (sameValue(d, recReaders.get(m.topic).readMessage(r.data))) t.decodedSame++;
  }
  check("message timestamps are header.stamp_ns", stampMismatch === 0, `${stampMismatch} differ`);
  const lines = [];
  let allFound = true;
  let topicsSeen = 0;
  for (const [topic, t] of perTopic) {
    if (topic === "ECM/image_raw") continue;
    topicsSeen++;
    const expect = t.n - t.own;
    if (t.found !== expect || t.decodedSame !== t.found) allFound = false;
    lines.push(`${topic} ${t.found}/${expect}`);
  }
  check("every hfv message after the first tick is in the recording, byte for byte, and decodes the same",
        allFound && topicsSeen >= 15, lines.join(", "));
  for (const topic of ["hfv/clock", "PSM1/measured_js", "hfv/features", "PSM1/body/measured_cf", "PSM1/servo_jp", "hfv/ground_truth"]) {
    const t = perTopic.get(topic);
    check(`${topic}: messages of most ticks arrived`, t !== undefined && t.n >= 0.9 * (perTopic.get("hfv/clock")?.n ?? 1e9),
          t ? `${t.n} messages` : "none");
  }

  // Time frames: each is the stamp of a recorded clock sample, in order.
  const clockStamps = new Set((rec.byTopic.get("hfv/clock") ?? []).map((r) => r.publishTime));
  const times = got.times;
  check("time frames follow the sim clock (each a recorded hfv/clock stamp, never going back)",
        times.length >= 100 && times.every((t, i) => clockStamps.has(t) && (i === 0 || t >= times[i - 1])),
        `${times.length} frames, last ${times.at(-1)} ns`);

  // Parameters.
  const set = got.parameters.find((p) => p.id === "set-rate");
  const get = got.parameters.find((p) => p.id === "get-rates");
  check("setParameters image_rate_hz = 10, scene_rate_hz = 30 is answered with the new values",
        set?.parameters?.some((p) => p.name === "image_rate_hz" && p.value === 10) &&
        set?.parameters?.some((p) => p.name === "scene_rate_hz" && p.value === 30), JSON.stringify(set?.parameters));
  check("getParameters returns both rates", get?.parameters?.length === 2 &&
        get.parameters.some((p) => p.name === "scene_rate_hz" && p.value === 30), JSON.stringify(get?.parameters));

  // Unsubscribe / subscribe. Frames the server had sent before it read the unsubscribe arrive under the old id;
  // how many depends on the machine's load, so it is printed, not bounded. What is checked: the old id went
  // quiet for QUIET_TICKS ticks before the new subscription, the recording has heartbeats inside that quiet
  // window (so the channel was live and the server held them back), none arrived under any id in the window,
  // nothing came under the old id after it, and heartbeats came again under the new id.
  const u = got.unsubscribed;
  if (u && u.resubscribedAt !== undefined) {
    const window = got.messages.slice(u.quietFrom, u.resubscribedAt);
    const clocks = window.filter((m) => m.topic === "hfv/clock").map((m) => m.timestamp);
    const from = clocks[0], to = clocks.at(-1);
    const heldBack = (rec.byTopic.get("hfv/heartbeat") ?? []).filter((r) => r.publishTime > from && r.publishTime < to).length;
    const during = window.filter((m) => m.topic === "hfv/heartbeat" || m.topic === "?retired-subscription").length;
    const late = got.messages.slice(u.resubscribedAt).filter((m) => m.topic === "?retired-subscription").length;
    const after = got.messages.slice(u.resubscribedAt).filter((m) => m.topic === "hfv/heartbeat").length;
    const inFlight = got.messages.filter((m) => m.topic === "?retired-subscription").length;
    check("unsubscribe stops a channel and a new subscribe starts it again",
          clocks.length >= QUIET_TICKS && heldBack >= 2 && during === 0 && late === 0 && after > 0,
          `${inFlight} already sent under the old id; then ${clocks.length} ticks with ${heldBack} recorded heartbeats ` +
          `and ${during} received; ${late} under the old id after; ${after} under the new id`);
  } else {
    check("unsubscribe stops a channel and a new subscribe starts it again", false,
          u ? "the old subscription never went quiet" : "never unsubscribed");
  }

  // RawImage frames against the CDR frames of the same stamp.
  const imageReader = readers.get("ECM/image_raw");
  const cdrImages = new Map();
  for (const m of got.messages) {
    if (m.topic === "ECM/image_raw" && m.data) cdrImages.set(m.timestamp, imageReader.readMessage(m.data));
  }
  let imagesCompared = 0, imagesSame = 0, rawCount = 0;
  for (const m of got.messages) {
    if (m.topic !== "foxglove/image") continue;
    rawCount++;
    if (!m.data) continue;
    const j = JSON.parse(new TextDecoder().decode(m.data));
    const cdr = cdrImages.get(m.timestamp);
    if (!cdr) continue;
    imagesCompared++;
    const pixels = Buffer.from(j.data, "base64");
    const n = cdr.height * cdr.step;
    if (j.width === cdr.width && j.height === cdr.height && j.step === cdr.step && j.encoding === "rgb8" &&
        pixels.length === n && Buffer.compare(pixels, Buffer.from(cdr.data.buffer, cdr.data.byteOffset, n)) === 0) {
      imagesSame++;
    }
  }
  check("foxglove/image frames equal the CDR frames of the same stamp, pixel for pixel",
        imagesCompared >= 2 && imagesSame === imagesCompared, `${imagesSame}/${imagesCompared} compared, ${rawCount} frames`);

  // The scene and the transforms against the truth of the same tick.
  const truth = new Map();
  const truthReader = recReaders.get("hfv/ground_truth");
  for (const r of rec.byTopic.get("hfv/ground_truth") ?? []) truth.set(r.publishTime, truthReader.readMessage(r.data));
  const coloursReader = recReaders.get("hfv/landmark_colours");
  const colours = (rec.byTopic.get("hfv/landmark_colours") ?? []).map((r) => [r.publishTime, coloursReader.readMessage(r.data)]);
  const tickNs = 33_000_000n;
  let scenes = 0, tipsChecked = 0, tipWorst = 0, colourChecked = 0, colourOk = 0, statics = 0;
  let tfChecked = 0, tfWorst = 0, camChecked = 0, camWorst = 0, scopeChecked = 0, scopeWorst = 0;
  // ECM/measured_cp (X_EC) per stamp: E -> C and the endoscope's camera end follow it (that tick's or the one before,
  // whichever the bridge had when the joint state came).
  const cps = new Map();
  const cpReader = recReaders.get("ECM/measured_cp");
  for (const r of rec.byTopic.get("ECM/measured_cp") ?? []) cps.set(r.publishTime, cpReader.readMessage(r.data));
  const cpNear = (stamp) => [cps.get(stamp), cps.get(stamp - tickNs)].filter((c) => c);
  let X_WE = null;  // from the W -> E transforms
  const rgbOf = (c) => [c.r, c.g, c.b].map((x) => Math.round(255 * x)).join(",");
  for (const m of got.messages) {
    if (m.topic === "foxglove/scene" && m.data) {
      const update = JSON.parse(new TextDecoder().decode(m.data));
      const ids = update.entities.map((e) => e.id);
      if (ids.includes("skin")) statics++;
      if (!ids.includes("arm")) continue;
      scenes++;
      const scope = update.entities.find((e) => e.id === "endoscope");
      if (scope && X_WE) {
        // The shaft's camera end (the cylinder's centre + half its length along its z) is X_WE * p_EC.
        const c = scope.cylinders[0];
        const z = rotate(c.pose.orientation, { x: 0, y: 0, z: 0.5 * c.size.z });
        const end = [c.pose.position.x + z[0], c.pose.position.y + z[1], c.pose.position.z + z[2]];
        const d = Math.min(...cpNear(m.timestamp).map((cp) => {
          const p = rotate(X_WE.rotation, { x: cp.position_m[0], y: cp.position_m[1], z: cp.position_m[2] });
          return Math.hypot(end[0] - p[0] - X_WE.translation.x, end[1] - p[1] - X_WE.translation.y,
                            end[2] - p[2] - X_WE.translation.z);
        }));
        if (Number.isFinite(d)) {
          scopeWorst = Math.max(scopeWorst, d);
          scopeChecked++;
        }
      }
      const arm = update.entities.find((e) => e.id === "arm");
      const tip = arm.lines[0].points.at(-1);
      const t = truth.get(m.timestamp);
      if (t) {
        const p = t.X_WT_position_m;
        tipWorst = Math.max(tipWorst, Math.hypot(tip.x - p[0], tip.y - p[1], tip.z - p[2]));
        tipsChecked++;
      }
      // The skin quartets' colours: the status of a landmark colour sample within 3 ticks of the update.
      const spheres = update.entities.find((e) => e.id === "landmarks").spheres;
      const near = colours.filter(([s]) => s >= m.timestamp - 3n * tickNs && s <= m.timestamp + 3n * tickNs).map(([, c]) => c);
      const before = colours.filter(([s]) => s <= m.timestamp).at(-1);
      if (before) near.push(before[1]);
      if (near.length === 0) continue;
      colourChecked++;
      const palette = { 0: "255,210,0", 1: "255,0,0", 2: "0,200,0", 3: "255,210,0" };
      const ok = near.some((c) => {
        for (let q = 0; q < c.spot_count; q++) {
          for (let k = 0; k < 4; k++) if (rgbOf(spheres[4 * q + k].color) !== palette[c.spots[q]]) return false;
        }
        return true;
      });
      if (ok) colourOk++;
    } else if (m.topic === "foxglove/tf" && m.data) {
      const tf = JSON.parse(new TextDecoder().decode(m.data)).transforms;
      const wr = tf.find((x) => x.child_frame_id === "R");
      const rt = tf.find((x) => x.child_frame_id === "T");
      const we = tf.find((x) => x.child_frame_id === "E");
      const ec = tf.find((x) => x.child_frame_id === "C");
      if (we && we.parent_frame_id === "W") X_WE = we;
      if (ec && ec.parent_frame_id === "E") {
        // Position apart, plus 1 - |q . q'| (q and -q are one rotation).
        const d = Math.min(...cpNear(m.timestamp).map((cp) => {
          const o = cp.orientation_xyzw, r = ec.rotation;
          return Math.hypot(ec.translation.x - cp.position_m[0], ec.translation.y - cp.position_m[1],
                            ec.translation.z - cp.position_m[2]) +
                 (1 - Math.abs(r.x * o[0] + r.y * o[1] + r.z * o[2] + r.w * o[3]));
        }));
        if (Number.isFinite(d)) {
          camWorst = Math.max(camWorst, d);
          camChecked++;
        }
      }
      const t = truth.get(m.timestamp);
      if (!wr || !rt || !t) continue;
      // p_W = X_WR * p_R: rotate the R -> T translation by W -> R's quaternion, then add its translation.
      const r = rotate(wr.rotation, rt.translation);
      const p = t.X_WT_position_m;
      tfWorst = Math.max(tfWorst, Math.hypot(r[0] + wr.translation.x - p[0], r[1] + wr.translation.y - p[1],
                                             r[2] + wr.translation.z - p[2]));
      tfChecked++;
    }
  }
  check("foxglove/scene: the static skin and spot frames came on subscribing", statics >= 1, `${statics}`);
  check("foxglove/scene: the arm's tip (FK of the measured joints) is the true tool position of its tick within 0.1 mm",
        tipsChecked >= 5 && tipWorst <= 1e-4, `${tipsChecked} updates, worst ${(tipWorst * 1e3).toFixed(4)} mm`);
  check("foxglove/scene: skin landmark colours follow the recorded landmark colours",
        colourChecked >= 5 && colourOk === colourChecked, `${colourOk}/${colourChecked} (${scenes} updates)`);
  check("foxglove/tf: W -> R -> T is the true tool position of its tick within 0.1 mm",
        tfChecked >= 5 && tfWorst <= 1e-4, `${tfChecked} transforms, worst ${(tfWorst * 1e3).toFixed(4)} mm`);
  check("foxglove/tf: E -> C is the recorded ECM/measured_cp (X_EC)",
        camChecked >= 5 && camWorst <= 1e-9, `${camChecked} transforms, worst ${camWorst.toExponential(2)}`);
  check("foxglove/scene: the endoscope ends at the recorded camera position in W (W -> E times ECM/measured_cp)",
        scopeChecked >= 5 && scopeWorst <= 1e-9, `${scopeChecked} updates, worst ${(scopeWorst * 1e3).toExponential(2)} mm`);
  finish();
}

if (mode === "collect") await collect();
else if (mode === "compare") compare();
else {
  console.error("usage: node client.mjs collect --url URL --out FILE [--until-tick N] [--seconds S] | compare --in FILE --mcap RUN.mcap");
  process.exit(2);
}
