// Independent check of an hfv MCAP file with the official MCAP TypeScript library (@mcap/core) and Foxglove's
// OMG IDL parser and CDR deserialiser: nothing here shares code with common/mcap.
//
//   node check_mcap.mjs FILE.mcap [EXPECTED.json]
//
// Checks, each printed as "ok" or "FAIL":
//  - the stream reader reads every record with CRC validation on (chunk CRCs);
//  - the data-section CRC of Data End, recomputed here with @foxglove/crc;
//  - the indexed reader (footer, summary CRC, chunk and message indexes) reads the same messages, chunk CRCs
//    validated, and the Statistics counts per channel equal what was read;
//  - every schema is "omgidl", named hfv::msg::*, parses, and decodes every message of its channels; each
//    message's header.seq equals the record's sequence and header.stamp_ns its publish_time;
//  - chunks are read through the zstd decompressor of fzstd (a separate implementation from libzstd), and every
//    chunk's compression is zstd or none;
//  - a foxglove.RawImage channel (schema encoding jsonschema, message encoding json) holds JSON frames whose
//    base64 data is height * step bytes and whose timestamp equals the record's publish_time;
//  - EXPECTED.json, if given ({"topic": count, ...}), equals the counts per channel read here.
// Ends with "N passed, N failed"; exit code 1 if any check failed.
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";

const require = createRequire(import.meta.url);
const { crc32 } = require("@foxglove/crc");
const { parseIDL } = require("@foxglove/omgidl-parser");
const { MessageReader } = require("@foxglove/omgidl-serialization");
const fzstd = require("fzstd");

// @mcap/core calls this for every zstd chunk (it bundles no decompressor of its own).
const decompressHandlers = {
  zstd: (buffer, decompressedSize) => fzstd.decompress(buffer, new Uint8Array(Number(decompressedSize))),
};

const [file, expectedFile] = process.argv.slice(2);
if (!file) {
  console.error("usage: node check_mcap.mjs FILE.mcap [EXPECTED.json]");
  process.exit(2);
}
const bytes = new Uint8Array(readFileSync(file));
let passed = 0;
let failed = 0;
function check(name, ok, detail = "") {
  if (ok) {
    passed++;
    console.log(`ok    ${name}${detail ? ": " + detail : ""}`);
  } else {
    failed++;
    console.log(`FAIL  ${name}${detail ? ": " + detail : ""}`);
  }
}
function attempt(name, fn) {
  try {
    return fn();
  } catch (e) {
    check(name, false, String(e && e.message ? e.message : e));
    return undefined;
  }
}

// ----- stream reader, CRCs on -----
const streamCounts = new Map();  // topic -> count
const channels = new Map();      // id -> channel
const schemas = new Map();       // id -> schema
const messagesByChannel = new Map();
let dataEnd;
let statistics;
let footer;
let records = 0;
attempt("stream read with validateCrcs", () => {
  const reader = new McapStreamReader({ validateCrcs: true, decompressHandlers });
  reader.append(bytes);
  for (let r; (r = reader.nextRecord()); ) {
    records++;
    if (r.type === "Schema") schemas.set(r.id, r);
    else if (r.type === "Channel") channels.set(r.id, r);
    else if (r.type === "Message") {
      const topic = channels.get(r.channelId).topic;
      streamCounts.set(topic, (streamCounts.get(topic) ?? 0) + 1);
      if (!messagesByChannel.has(r.channelId)) messagesByChannel.set(r.channelId, []);
      messagesByChannel.get(r.channelId).push(r);
    } else if (r.type === "DataEnd") dataEnd = r;
    else if (r.type === "Statistics") statistics = r;
    else if (r.type === "Footer") footer = r;
  }
  check("stream read with validateCrcs", reader.done(), `${records} records, ${[...streamCounts.values()].reduce((a, b) => a + b, 0)} messages`);
});

// ----- data-section CRC -----
if (dataEnd && footer) {
  const dataEndOffset = Number(footer.summaryStart) - 13;  // Data End is the 13-byte record right before the summary
  const crc = crc32(bytes.subarray(0, dataEndOffset));
  check("data section CRC", dataEnd.dataSectionCrc !== 0 && crc === dataEnd.dataSectionCrc,
        `computed ${crc}, Data End says ${dataEnd.dataSectionCrc}`);
} else {
  check("data section CRC", false, "no Data End or Footer");
}

// ----- indexed reader -----
const readable = {
  size: async () => BigInt(bytes.byteLength),
  read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
};
let indexed;
try {
  indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  check("indexed reader: footer, summary and its CRC", true,
        `${indexed.chunkIndexes.length} chunk indexes, ${indexed.channelsById.size} channels`);
} catch (e) {
  check("indexed reader: footer, summary and its CRC", false, String(e.message ?? e));
}
if (indexed) {
  const indexedCounts = new Map();
  try {
    for await (const m of indexed.readMessages({ validateCrcs: true })) {
      const topic = indexed.channelsById.get(m.channelId).topic;
      indexedCounts.set(topic, (indexedCounts.get(topic) ?? 0) + 1);
    }
    const same = [...channels.values()].every((c) => (indexedCounts.get(c.topic) ?? 0) === (streamCounts.get(c.topic) ?? 0));
    check("indexed readMessages (chunk CRCs validated) = stream read", same);
  } catch (e) {
    check("indexed readMessages (chunk CRCs validated) = stream read", false, String(e.message ?? e));
  }
  const compressions = new Map();
  for (const ci of indexed.chunkIndexes) compressions.set(ci.compression, (compressions.get(ci.compression) ?? 0) + 1);
  check("every chunk is zstd or uncompressed", [...compressions.keys()].every((c) => c === "zstd" || c === ""),
        [...compressions.entries()].map(([c, n]) => `${n} ${c || "none"}`).join(", "));
  const stats = indexed.statistics;
  const statsOk = stats !== undefined && [...channels.values()].every(
      (c) => Number(stats.channelMessageCounts.get(c.id) ?? 0n) === (streamCounts.get(c.topic) ?? 0));
  check("Statistics per-channel counts = messages read", statsOk,
        stats ? `${stats.messageCount} messages, ${stats.chunkCount} chunks` : "no Statistics");
}

// ----- schemas and CDR payloads -----
const readers = new Map();
const jsonImageSchemas = new Set();
for (const s of schemas.values()) {
  if (s.encoding === "jsonschema" && s.name === "foxglove.RawImage") {
    const parsed = attempt(`schema ${s.id} ${s.name} is JSON`, () => JSON.parse(new TextDecoder().decode(s.data)));
    check(`schema ${s.id} ${s.name} (jsonschema) describes data`, parsed?.properties?.data?.type === "string");
    jsonImageSchemas.add(s.id);
    continue;
  }
  const okName = s.encoding === "omgidl" && /^hfv::msg::[A-Za-z]+$/.test(s.name);
  check(`schema ${s.id} ${s.name} is omgidl`, okName, s.encoding);
  const defs = attempt(`schema ${s.name} parses`, () => parseIDL(new TextDecoder().decode(s.data)));
  if (defs) {
    const reader = attempt(`schema ${s.name} resolves`, () => new MessageReader(s.name, defs));
    if (reader) readers.set(s.id, reader);
  }
}
for (const c of channels.values()) {
  if (!jsonImageSchemas.has(c.schemaId)) continue;
  const msgs = messagesByChannel.get(c.id) ?? [];
  let bad = 0;
  let detail = "";
  for (const m of msgs) {
    try {
      const j = JSON.parse(new TextDecoder().decode(m.data));
      const data = Buffer.from(j.data, "base64");
      const stamp = BigInt(j.timestamp.sec) * 1000000000n + BigInt(j.timestamp.nsec);
      if (data.length !== j.height * j.step || j.step < j.width * 3 || stamp !== m.publishTime ||
          !["rgb8", "bgr8"].includes(j.encoding)) {
        bad++;
      }
      detail ||= `${j.width}x${j.height} ${j.encoding}, frame ${j.frame_id}`;
    } catch (e) {
      bad++;
    }
  }
  check(`channel ${c.topic}: ${msgs.length} foxglove.RawImage frames (json): data = height * step, timestamp = publish_time`,
        c.messageEncoding === "json" && msgs.length > 0 && bad === 0, `${bad} bad; ${detail}`);
}
for (const c of channels.values()) {
  if (jsonImageSchemas.has(c.schemaId)) continue;
  if (c.messageEncoding !== "cdr") {
    check(`channel ${c.topic} encoding`, false, c.messageEncoding);
    continue;
  }
  const reader = readers.get(c.schemaId);
  const msgs = messagesByChannel.get(c.id) ?? [];
  if (!reader || msgs.length === 0) continue;
  let bad = 0;
  let first;
  let lastSeq = -1n;
  let monotonic = true;
  for (const m of msgs) {
    let d;
    try {
      d = reader.readMessage(m.data);
    } catch (e) {
      bad++;
      continue;
    }
    first ??= d;
    const seq = BigInt(d.header.seq);
    const stamp = BigInt(d.header.stamp_ns);
    if (Number(seq & 0xffffffffn) !== m.sequence || (stamp >= 0n && stamp !== m.publishTime)) bad++;
    if (c.topic !== "hfv/heartbeat" && seq <= lastSeq) monotonic = false;  // one writer per topic but heartbeat
    lastSeq = seq;
  }
  check(`channel ${c.topic}: ${msgs.length} messages decode, header.seq = sequence, stamp = publish_time`, bad === 0,
        `${bad} bad; first header.tick ${first?.header.tick}`);
  if (c.topic !== "hfv/heartbeat") check(`channel ${c.topic}: header.seq increases`, monotonic);
}

// ----- expected counts -----
if (expectedFile) {
  const expected = JSON.parse(readFileSync(expectedFile, "utf8"));
  for (const [topic, n] of Object.entries(expected)) {
    check(`count of ${topic}`, (streamCounts.get(topic) ?? 0) === n, `read ${streamCounts.get(topic) ?? 0}, expected ${n}`);
  }
}

console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
