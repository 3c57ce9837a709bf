// Opens view.html in headless Chromium (Debian's), driven over the DevTools protocol with the `ws` package:
// the page connects to hfv-foxglove itself and draws a live camera frame; once its title says "drawn", the
// page is captured as PNG.
//   node screenshot.mjs --chromium PATH --url ws://127.0.0.1:PORT --after-ns N --out FILE.png [--timeout S]
// Chromium runs as a child of this process, with a fresh profile folder (removed at exit); it is ended when
// this script ends (the test that starts this script ends its whole process group in any case).
import { spawn } from "node:child_process";
import { existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const WebSocket = require("ws");
const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const chromiumPath = opt("--chromium", "/usr/bin/chromium");
const url = opt("--url", "ws://127.0.0.1:8765");
const afterNs = opt("--after-ns", "0");
const out = opt("--out");
const timeoutS = Number(opt("--timeout", "60"));
const here = path.dirname(fileURLToPath(import.meta.url));
const page = `file://${here}/view.html?url=${encodeURIComponent(url)}&after_ns=${afterNs}`;

const profile = mkdtempSync(path.join(tmpdir(), "hfv_foxglove_chromium_"));
const chromium = spawn(chromiumPath, ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
  "--no-default-browser-check", `--user-data-dir=${profile}`, "--remote-debugging-port=0",
  "--remote-debugging-address=127.0.0.1", "--window-size=640,520", "about:blank"], { stdio: ["ignore", "ignore", "pipe"] });
let stderr = "";
chromium.stderr.on("data", (d) => (stderr += d));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
function fail(why) {
  console.log(`screenshot: FAIL ${why}`);
  if (stderr) console.log(stderr.split("\n").slice(-10).join("\n"));
  cleanup();
  process.exit(1);
}
function cleanup() {
  try {
    chromium.kill("SIGKILL");
  } catch {}
  try {
    rmSync(profile, { recursive: true, force: true });
  } catch {}
}
const deadline = Date.now() + timeoutS * 1000;

// The DevTools port: Chromium writes it into the profile folder.
let port;
while (!port) {
  if (Date.now() > deadline) fail("Chromium gave no DevTools port");
  const file = path.join(profile, "DevToolsActivePort");
  if (existsSync(file)) port = Number(readFileSync(file, "utf8").split("\n")[0]) || undefined;
  await sleep(100);
}
const targets = await (await fetch(`http://127.0.0.1:${port}/json/list`)).json();
const target = targets.find((t) => t.type === "page");
if (!target) fail("no page target");
const cdp = new WebSocket(target.webSocketDebuggerUrl);
await new Promise((resolve, reject) => {
  cdp.once("open", resolve);
  cdp.once("error", reject);
});
let nextId = 1;
const pending = new Map();
cdp.on("message", (raw) => {
  const m = JSON.parse(raw);
  if (m.id && pending.has(m.id)) {
    pending.get(m.id)(m);
    pending.delete(m.id);
  }
});
const send = (method, params = {}) =>
  new Promise((resolve) => {
    const id = nextId++;
    pending.set(id, resolve);
    cdp.send(JSON.stringify({ id, method, params }));
  });
const evaluate = async (expr) => (await send("Runtime.evaluate", { expression: expr, returnByValue: true })).result?.result?.value;

await send("Page.enable");
await send("Emulation.setDeviceMetricsOverride", { width: 640, height: 520, deviceScaleFactor: 1, mobile: false });
await send("Page.navigate", { url: page });
let title = "";
while (!title.startsWith("drawn")) {
  if (Date.now() > deadline) fail(`the page never drew a frame stamped >= ${afterNs} ns (title "${title}", ${await evaluate("document.getElementById('info').textContent")})`);
  if (title === "error") fail("the page's socket failed");
  await sleep(200);
  title = (await evaluate("document.title")) ?? "";
}
const shot = await send("Page.captureScreenshot", { format: "png", clip: { x: 0, y: 0, width: 640, height: 480, scale: 1 } });
if (!shot.result?.data) fail("no screenshot data");
writeFileSync(out, Buffer.from(shot.result.data, "base64"));
console.log(`screenshot: ${title} -> ${out} (${await evaluate("document.getElementById('info').textContent")})`);
cdp.close();
cleanup();
process.exit(0);
