#!/usr/bin/env python3
"""Per-tick instruction counts from callgrind_loop.sh's runs: for each service, (long - short) / (their tick
difference) of the program total and of every function's inclusive count (callgrind_annotate --inclusive), then
the top cost centres and one line per category (the largest inclusive function matching it; categories overlap:
an allocation inside a DDS write counts in both).

Usage: callgrind_summary.py --out DIR --services "sim camera ..." [--top N]
"""
import argparse
import json
import os
import re

LINE = re.compile(r"^\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*?)\s*$")
# Frames that only carry their callees (thread entry points, the program itself).
GENERIC = re.compile(r"PROGRAM TOTALS|^\?\?\?:0x|start_thread|clone3?\b|_start\b|__libc_start|main\b|"
                     r"std::thread::_State_impl|execute_native_thread_routine|_dl_|0x[0-9a-f]+ \[")
CATEGORIES = [
    ("DDS receive (listen threads: UDP and SHM)", r"perform_listen_operation"),
    ("DDS message processing (MessageReceiver)", r"MessageReceiver::processCDRMsg"),
    ("DDS send (DataWriterImpl::write)", r"DataWriterImpl::write\b|DataWriterImpl::create_new_change"),
    ("DDS periodic events (heartbeats, acknacks, timers)", r"ResourceEvent::event_service|TimedEventImpl::trigger"),
    ("CDR serialize", r"PubSubType::serialize\b"),
    ("CDR deserialize", r"PubSubType::deserialize\b"),
    ("listener callbacks (on_data_available)", r"::on_data_available\b"),
    ("take (DataReader take / read)", r"DataReaderImpl::(take|read_or_take)"),
    ("hybrid / home law (hfv::control)", r"hfv::control::"),
    ("IK (hfv::ik)", r"hfv::ik::"),
    ("physics (Bullet stepSimulation)", r"::stepSimulation\b"),
    ("rendering (hfv-sim frame)", r"Render"),
    ("feature extraction (hfv::vision)", r"hfv::vision::"),
    ("force chain (hfv::force)", r"hfv::force::"),
    ("logging (hfv::service log, stdio)", r"hfv::service::Log|hfv::service::.*log|vfprintf"),
    ("service heartbeat", r"[Hh]eartbeat(Publisher|::Publish)"),
    ("allocation (malloc / free / new / delete)", r"^[^ ]*:(malloc|free|operator new|operator delete)"),
    ("memcpy / memmove", r"__memcpy|__memmove|memcpy@|memmove"),
    ("mutex / condition variable", r"pthread_mutex_(lock|unlock)|pthread_cond_"),
]


def parse(path):
    total, funcs = 0, {}
    with open(path) as f:
        for line in f:
            m = LINE.match(line)
            if not m:
                continue
            n = int(m.group(1).replace(",", ""))
            name = m.group(2)
            if name == "PROGRAM TOTALS":
                total = n
            else:
                funcs[name] = funcs.get(name, 0) + n
    return total, funcs


def ticks(run_dir):
    with open(run_dir + "/summary.json") as f:
        s = json.load(f)
    return int(s.get("ticks_total", s.get("ticksTotal", 0)))


def native_cpu(out, services):
    """CPU us per tick (user, system) per service from the native runs' /proc samples, long minus short."""
    runs = {}
    for len_ in ("short", "long"):
        with open(f"{out}/native.{len_}/procs.json") as f:
            p = json.load(f)
        runs[len_] = (ticks(f"{out}/native.{len_}"), p)
    dt = runs["long"][0] - runs["short"][0]
    res = {}
    for s in services:
        hz = runs["long"][1]["clk_tck"]
        u = [runs[l][1]["services"][s]["utime_ticks"] for l in ("short", "long")]
        k = [runs[l][1]["services"][s]["stime_ticks"] for l in ("short", "long")]
        c = [runs[l][1]["services"][s]["voluntary_ctxt_switches"] + runs[l][1]["services"][s]["nonvoluntary_ctxt_switches"]
             for l in ("short", "long")]
        res[s] = (1e6 * (u[1] - u[0]) / hz / dt, 1e6 * (k[1] - k[0]) / hz / dt, (c[1] - c[0]) / dt)
    return res


def short(name, width=110):
    name = re.sub(r" \[[^\]]*\]$", "", name)  # the object file
    name = re.sub(r"^[^:]*\.(cpp|cc|hpp|h|c|hxx):", "", name)
    name = re.sub(r"^\?\?\?:", "", name)
    return name if len(name) <= width else name[: width - 3] + "..."


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--services", required=True)
    ap.add_argument("--top", type=int, default=15)
    a = ap.parse_args()
    rows = []
    for s in a.services.split():
        t_short, t_long = ticks(f"{a.out}/{s}.short"), ticks(f"{a.out}/{s}.long")
        tot_s, f_s = parse(f"{a.out}/{s}.short.txt")
        tot_l, f_l = parse(f"{a.out}/{s}.long.txt")
        dt = t_long - t_short
        per_tick = (tot_l - tot_s) / dt
        rows.append((s, per_tick, tot_s, tot_l, t_short, t_long))
        print(f"== hfv-{s}: {per_tick / 1e6:.3f} M instructions per tick "
              f"(short run {tot_s / 1e6:.1f} M over {t_short} ticks, long {tot_l / 1e6:.1f} M over {t_long})")
        # A function listed under several files (its inlined header parts) keeps its largest inclusive count.
        diff = {}
        for k in set(f_l) | set(f_s):
            name = short(k, 10000)
            diff[name] = max(diff.get(name, float("-inf")), (f_l.get(k, 0) - f_s.get(k, 0)) / dt)
        print("  categories (the largest inclusive function matching; they overlap):")
        for label, pattern in CATEGORIES:
            rx = re.compile(pattern)
            best = max(((v, k) for k, v in diff.items() if rx.search(k)), default=None)
            if best is None or best[0] <= 0:
                continue
            print(f"    {best[0] / 1e3:9.1f} k/tick {100 * best[0] / per_tick:5.1f} %  {label}: {short(best[1], 80)}")
        print(f"  top {a.top} inclusive per tick (thread entry points left out):")
        shown = 0
        for k, v in sorted(diff.items(), key=lambda kv: -kv[1]):
            if GENERIC.search(k):
                continue
            print(f"    {v / 1e3:9.1f} k/tick {100 * v / per_tick:5.1f} %  {short(k)}")
            shown += 1
            if shown >= a.top:
                break
    services = [r[0] for r in rows]
    cpu = native_cpu(a.out, services) if os.path.isdir(f"{a.out}/native.long") else {}
    print("\n| service | instructions per tick (callgrind, user space) | native CPU per tick: user + system | "
          "context switches per tick |")
    print("|---|---|---|---|")
    for s, pt, ts, tl, ks, kl in rows:
        c = f"{cpu[s][0]:.0f} + {cpu[s][1]:.0f} us | {cpu[s][2]:.1f}" if s in cpu else "- | -"
        print(f"| hfv-{s} | {pt / 1e6:.3f} M | {c} |")
    tot_c = (f"{sum(v[0] for v in cpu.values()):.0f} + {sum(v[1] for v in cpu.values()):.0f} us" if cpu else "-")
    tot_x = f"{sum(v[2] for v in cpu.values()):.1f}" if cpu else "-"
    print(f"| all | {sum(r[1] for r in rows) / 1e6:.3f} M | {tot_c} | {tot_x} |")


if __name__ == "__main__":
    main()
