#!/usr/bin/env python3
"""Collects one deploy/bench run folder into results.json and results.md and prints the summary table.

Inputs in the folder (each optional; what is missing is left out): components/<bench>.json (Google Benchmark
JSON), transport.json (tests/bench/transport_bench), loop_lockstep/ and loop_realtime/ (tests/bench/closed_loop.sh:
summary.json, procs.json, probe.json, logs/sim.log), machine.json. Targets are those of docs/METHOD.md §Bar; every ratio is
figure / target, or figure / the baseline measured in the same run where there is one. Nothing is asserted.
Usage: summarise.py RUN_DIR
"""
import json
import os
import re
import sys

MIB = 1024.0

# (benchmark binary, benchmark name, row label, target in us or None, baseline benchmark name or None)
COMPONENTS = [
    ("control_bench", "BM_FkJacobian", "FK + Jacobian", None, None),
    ("control_bench", "BM_IkSolve", "IK solve (to convergence, seed one tick away)", 50.0, None),
    ("control_bench", "BM_InteractionPseudoInverse", "interaction matrix 8x6 + pseudo-inverse", None, None),
    ("control_bench", "BM_HybridLawStep", "hybrid law step", None, None),
    ("render_bench", "BM_Render/noise_on_static_camera", "render a 640x480 frame (noise + blur on)", 1000.0, None),
    ("vision_bench", "BM_ExtractFrame", "extract features from a frame", 1000.0, "BM_BaselineThresholdContours"),
    ("vision_bench", "BM_BaselineThresholdContours", "threshold + contours + moments (baseline)", None, None),
    ("force_bench", "BM_ForceChainPerSample", "force chain per 1 kHz sample", None, None),
    ("force_bench", "BM_ForceChainPerTick", "force chain per tick (33 samples + report)", None, None),
    ("sim_world_bench", "BM_StepWithContact", "physics step with contact (Bullet)", None, None),
]
SERVICES = ["sim", "camera", "force", "controller", "ik", "supervisor"]


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def us(b):
    scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[b.get("time_unit", "ns")]
    return b["real_time"] * scale, b["cpu_time"] * scale


def components(run):
    rows = []
    found = {}
    for binary in sorted({c[0] for c in COMPONENTS}):
        data = load(os.path.join(run, "components", binary + ".json"))
        if not data:
            continue
        for b in data.get("benchmarks", []):
            if b.get("run_type", "iteration") == "iteration":
                found[(binary, b["name"])] = b
    for binary, name, label, target, baseline in COMPONENTS:
        b = found.get((binary, name))
        if b is None:
            continue
        real, cpu = us(b)
        row = {"name": name, "label": label, "binary": binary, "real_us": round(real, 3), "cpu_us": round(cpu, 3),
               "target_us": target, "ratio_to_target": round(real / target, 3) if target else None}
        if baseline and (binary, baseline) in found:
            base_real, _ = us(found[(binary, baseline)])
            row["baseline"] = baseline
            row["ratio_to_baseline"] = round(real / base_real, 2) if base_real > 0 else None
        rows.append(row)
    return rows


def loop(run, clock, suffix=""):
    """The closed loop of `clock` (suffix "_nosec": the same run with DDS Security off)."""
    d = os.path.join(run, "loop_" + clock + suffix)
    summary = load(os.path.join(d, "summary.json"))
    procs = load(os.path.join(d, "procs.json"))
    if summary is None and procs is None:
        return None
    out = {"clock": clock}
    wall = None
    # The run's sim ticks (summaries before ticks_total called them "ticks").
    ticks = summary.get("ticks_total", summary.get("ticks")) if summary else None
    if summary:
        spots = summary.get("spots", [])
        wall = summary.get("wall_time_s")
        out.update({
            "sim_time_s": summary.get("sim_time_s"), "wall_time_s": wall,
            "real_time_factor": summary.get("real_time_factor"),
            "spots": summary.get("spots_total", len(spots)), "spots_sutured": summary.get("spots_sutured", 0),
            "spots_met_bar": summary.get("spots_meeting_bar", 0), "ticks": ticks,
            "all_met_bar": summary.get("all_met_bar", False)})
    if procs:
        tck = procs.get("clk_tck", 100)
        per = {}
        for s in SERVICES:
            p = procs.get("services", {}).get(s)
            if not p:
                continue
            cpu_s = (p["utime_ticks"] + p["stime_ticks"]) / tck
            per[s] = {"cpu_s": round(cpu_s, 2), "cpu_pct_of_wall": round(100.0 * cpu_s / wall, 1) if wall else None,
                      "peak_rss_mib": round(p["vm_hwm_kb"] / MIB, 1), "rss_mib": round(p["vm_rss_kb"] / MIB, 1),
                      "threads": p["threads"], "alive_at_end": p["alive"],
                      "context_switches": p.get("voluntary_ctxt_switches", 0) + p.get("nonvoluntary_ctxt_switches", 0)}
            if ticks:
                per[s]["context_switches_per_tick"] = round(per[s]["context_switches"] / float(ticks), 1)
                per[s]["cpu_us_per_tick"] = round(1e6 * cpu_s / float(ticks), 0)
        out["processes"] = per
        if ticks and "udp_in_datagrams" in procs:
            out["udp_datagrams_per_tick"] = round(procs["udp_in_datagrams"] / float(ticks), 1)
        out["total_cpu_s"] = round(sum(v["cpu_s"] for v in per.values()), 2)
        # With the judge (closed_loop.sh measures it too): what hfv-inproc's one process is compared with.
        judge = load(os.path.join(d, "evaluate_rusage.json"))
        if judge and ticks:
            out["judge_cpu_s"] = round(judge["user_s"] + judge["sys_s"], 2)
            out["cpu_us_per_tick_all"] = round(1e6 * (out["total_cpu_s"] + out["judge_cpu_s"]) / float(ticks), 0)
    if clock == "realtime":
        probe = load(os.path.join(d, "probe.json"))
        if probe:
            out["probe"] = probe
        try:
            log = open(os.path.join(d, "logs", "sim.log")).read()
        except OSError:
            log = ""
        m = re.search(r"realtime rates over ([\d.]+) s: physics ([\d.]+) Hz \((\d+) steps\), images ([\d.]+) Hz, "
                      r"commands applied ([\d.]+) Hz \((\d+) without a known image\), slips (\d+)", log)
        if m:
            out["sim_rates"] = {"window_s": float(m.group(1)), "physics_hz": float(m.group(2)),
                                "images_hz": float(m.group(4)), "commands_applied_hz": float(m.group(5)),
                                "commands_without_image": int(m.group(6)), "slips": int(m.group(7))}
        m = re.search(r"image->command latency: n (\d+) p50_us (\d+) p99_us (\d+) max_us (\d+)", log)
        if m:
            out["image_to_command_us"] = {"n": int(m.group(1)), "p50": float(m.group(2)), "p99": float(m.group(3)),
                                          "max": float(m.group(4))}
            m = re.search(r"\(image tick (\d+) of \d+ images\), max_after_first_us (\d+), over 10 ms: (\d+)", log)
            if m:
                out["image_to_command_us"].update({"max_at_tick": int(m.group(1)),
                                                   "max_after_first": float(m.group(2)),
                                                   "over_10ms": int(m.group(3))})
            m = re.search(r"; p90_us (\d+) p95_us (\d+)", log)
            if m:
                out["image_to_command_us"].update({"p90": float(m.group(1)), "p95": float(m.group(2))})
    return out


def fmt(x, spec="{:.3g}"):
    return "-" if x is None else spec.format(x)


def inproc(run):
    """The same lockstep loop in one process (hfv-inproc): the floor the distributed loop is measured against."""
    d = os.path.join(run, "loop_inproc")
    summary = load(os.path.join(d, "summary.json"))
    ru = load(os.path.join(d, "rusage.json"))
    if summary is None or ru is None:
        return None
    ticks = int(summary.get("ticks_total", 0))  # a uint64: a string in protobuf's JSON
    wall = summary.get("wall_time_s")
    cpu = ru["user_s"] + ru["sys_s"]
    out = {"real_time_factor": summary.get("real_time_factor"), "wall_time_s": wall, "ticks": ticks,
           "spots": summary.get("spots_total"), "spots_met_bar": summary.get("spots_meeting_bar", 0),
           "cpu_s": round(cpu, 2), "process_wall_s": ru["wall_s"], "peak_rss_mib": round(ru["max_rss_kb"] / MIB, 1)}
    if ticks:
        out["wall_us_per_tick"] = round(1e6 * wall / ticks, 0) if wall else None
        out["cpu_us_per_tick"] = round(1e6 * cpu / ticks, 0)
    return out


def table(run, res):
    """Rows of (figure, value, target, ratio) for the summary and the markdown table."""
    rows = []
    for c in res.get("components", []):
        ratio = c.get("ratio_to_target")
        note = ""
        if c.get("ratio_to_baseline") is not None:
            note = " (x{:.2f} of {})".format(c["ratio_to_baseline"], c["baseline"])
        rows.append((c["label"], "{:.2f} us".format(c["real_us"]),
                     "<= {:.0f} us".format(c["target_us"]) if c["target_us"] else "-",
                     (fmt(ratio, "{:.2f}") + " of target" if ratio is not None else "-") + note))
    sf = res.get("socket_floor")
    if sf:
        for key, label in (("udp", "UDP on 127.0.0.1"), ("shm_futex", "shared memory + futex")):
            rows.append(("below DDS, {}: one sample in flight, {} B".format(label, sf["bytes"]),
                         "one-way {:.1f} us; CPU {:.1f} us a delivered sample".format(
                             sf[key]["one_way_us"], sf[key]["cpu_per_delivery_us"]), "-", "-"))
    for t in res.get("transport", []):
        if t.get("raw_loaned"):
            rows.append(("transport {} {} {} raw".format(t["clock"], t["topic"], t["qos"]),
                         "p50 {:.0f} / p99 {:.0f} / max {:.0f} us".format(t["raw"]["p50_us"], t["raw"]["p99_us"],
                                                                          t["raw"]["max_us"]), "-", "-"))
            continue
        h, r = t["hfv"], t["raw"]
        rows.append(("transport {} {} ({}, {} B)".format(t["clock"], t["topic"], t["qos"], t["payload_bytes"]),
                     "p50 {:.0f} / p99 {:.0f} / max {:.0f} us; burst {:.0f} msg/s ({}/{} received); CPU {} us a "
                     "delivered sample (raw {})".format(
                         h["p50_us"], h["p99_us"], h["max_us"], t["msgs_per_s"], t["burst_received"],
                         t["burst_sent"], fmt(t.get("cpu_per_sample_us"), "{:.1f}"),
                         fmt(t.get("raw_cpu_per_sample_us"), "{:.1f}")),
                     "-", "p50 x{} p99 x{} of raw".format(fmt(h["p50_us"] / r["p50_us"] if r["p50_us"] else None,
                                                                "{:.2f}"),
                                                            fmt(h["p99_us"] / r["p99_us"] if r["p99_us"] else None,
                                                                "{:.2f}"))))
    ls = res.get("lockstep")
    if ls:
        rtf = ls.get("real_time_factor")
        rows.append(("lockstep real-time factor ({} / {} spots met the bar)".format(ls.get("spots_met_bar"),
                                                                                     ls.get("spots")),
                     fmt(rtf, "x{:.2f}"), ">= x20", fmt(rtf / 20.0 if rtf else None, "{:.2f}") + " of target"))
        if ls.get("udp_datagrams_per_tick") is not None:
            rows.append(("lockstep UDP datagrams per tick (all processes)", str(ls["udp_datagrams_per_tick"]), "-",
                         "-"))
        for s, p in ls.get("processes", {}).items():
            rows.append(("lockstep hfv-{} CPU, peak RSS".format(s),
                         "{:.2f} s ({}% of wall, {} us/tick, {} switches/tick), {:.1f} MiB".format(
                             p["cpu_s"], p["cpu_pct_of_wall"], fmt(p.get("cpu_us_per_tick"), "{:.0f}"),
                             fmt(p.get("context_switches_per_tick"), "{:.1f}"), p["peak_rss_mib"]),
                         "RSS <= 64 MiB", "{:.2f} of target".format(p["peak_rss_mib"] / 64.0)))
    rt = res.get("realtime")
    if rt:
        sr = rt.get("sim_rates", {})
        pr = rt.get("probe", {}).get("rates_hz", {})
        for label, value, target, goal in [
                ("realtime physics rate (sim steps)", sr.get("physics_hz"), "1000 Hz +-1 %", 1000.0),
                ("realtime wrench sample rate (PSM1/raw_cf samples)", pr.get("wrench_samples"), "1000 Hz +-1 %", 1000.0),
                ("realtime image rate (sim)", sr.get("images_hz"), "30 Hz", 30.0),
                ("realtime features rate", pr.get("features"), "30 Hz", 30.0),
                ("realtime filtered wrench rate", pr.get("filtered_wrench"), "-", None),
                ("realtime commands applied (sim)", sr.get("commands_applied_hz"), "30 Hz", 30.0)]:
            rows.append((label, fmt(value, "{:.2f} Hz"), target, fmt(value / goal if value and goal else None,
                                                                     "{:.3f} of target")))
        lat = rt.get("image_to_command_us")
        if lat:
            rows.append(("realtime image -> command applied (n {})".format(lat["n"]),
                         ("p50 {:.0f} / p90 {:.0f} / p95 {:.0f}".format(lat["p50"], lat["p90"], lat["p95"]) if "p95" in lat
                          else "p50 {:.0f}".format(lat["p50"])) +
                         " / p99 {:.0f} / max {:.0f} us".format(lat["p99"], lat["max"]) +
                         ("" if "max_after_first" not in lat else
                          " (max at image tick {}; after the first command max {:.0f} us; {} over 10 ms)".format(
                              lat["max_at_tick"], lat["max_after_first"], lat["over_10ms"])),
                         "p99 <= 2000 us", "{:.2f} of target".format(lat["p99"] / 2000.0)))
        misses = rt.get("probe", {}).get("service_deadline_misses", {})
        probe_misses = rt.get("probe", {}).get("probe_deadline_misses", {})
        total = sum(misses.values()) + sum(probe_misses.values())
        rows.append(("realtime deadline misses over the run", "{} (services: {}; probe readers: {})".format(
            total, ", ".join("{} {}".format(k, v) for k, v in sorted(misses.items())),
            ", ".join("{} {}".format(k, v) for k, v in sorted(probe_misses.items()))), "0", "-"))
        rows.append(("realtime spots met the bar", "{} / {}".format(rt.get("spots_met_bar"), rt.get("spots")),
                     "all", "-"))
        for s, p in rt.get("processes", {}).items():
            rows.append(("realtime hfv-{} CPU, peak RSS".format(s),
                         "{:.2f} s ({}% of wall), {:.1f} MiB".format(p["cpu_s"], p["cpu_pct_of_wall"],
                                                                    p["peak_rss_mib"]),
                         "RSS <= 64 MiB", "{:.2f} of target".format(p["peak_rss_mib"] / 64.0)))
    # The floor: hfv-inproc, and the distributed loop (security on) as multiples of it, from this run.
    ip = res.get("inproc")
    if ip:
        rows.append(("lockstep in one process (hfv-inproc; {} / {} spots met the bar)".format(
            ip.get("spots_met_bar"), ip.get("spots")), "x{}: {} us wall, {} us CPU a tick, {:.1f} MiB".format(
                fmt(ip.get("real_time_factor"), "{:.2f}"), fmt(ip.get("wall_us_per_tick"), "{:.0f}"),
                fmt(ip.get("cpu_us_per_tick"), "{:.0f}"), ip["peak_rss_mib"]), "-", "the floor"))
        if ls and ls.get("ticks") and ls.get("wall_time_s") and ip.get("wall_us_per_tick"):
            wall_us = 1e6 * ls["wall_time_s"] / float(ls["ticks"])
            rows.append(("lockstep distributed / in one process: wall per tick", "{:.0f} / {:.0f} us".format(
                wall_us, ip["wall_us_per_tick"]), "<= 1.2x", "x{:.2f}".format(wall_us / ip["wall_us_per_tick"])))
            if ls.get("cpu_us_per_tick_all") and ip.get("cpu_us_per_tick"):
                rows.append(("lockstep distributed / in one process: CPU per tick (services and judge)",
                             "{:.0f} / {:.0f} us".format(ls["cpu_us_per_tick_all"], ip["cpu_us_per_tick"]),
                             "<= 1.3x", "x{:.2f}".format(ls["cpu_us_per_tick_all"] / ip["cpu_us_per_tick"])))
    # DDS Security's cost: the same loop with it on (the runs above) and off, in this run.
    for clock in ("lockstep", "realtime"):
        on, off = res.get(clock), res.get(clock + "_nosec")
        if not on or not off:
            continue
        if clock == "lockstep":
            a, b = on.get("real_time_factor"), off.get("real_time_factor")
            rows.append(("lockstep real-time factor, security on / off", "x{} / x{}".format(fmt(a, "{:.2f}"),
                                                                                          fmt(b, "{:.2f}")),
                         "on >= x20", fmt(a / b if a and b else None, "{:.3f}") + " (on / off)"))
        else:
            a = (on.get("image_to_command_us") or {}).get("p99")
            b = (off.get("image_to_command_us") or {}).get("p99")
            rows.append(("realtime image -> command p99, security on / off", "{} / {} us".format(
                fmt(a, "{:.0f}"), fmt(b, "{:.0f}")), "on <= 2000 us", fmt(a / b if a and b else None, "{:.3f}") +
                " (on / off)"))
    return rows


def main():
    run = sys.argv[1]
    res = {"run": os.path.basename(os.path.normpath(run))}
    machine = load(os.path.join(run, "machine.json"))
    if machine:
        res["machine"] = machine
    res["components"] = components(run)
    transport = load(os.path.join(run, "transport.json"))
    if transport is not None:
        res["transport"] = transport
    socket_floor = load(os.path.join(run, "socket_floor.json"))
    if socket_floor is not None:
        res["socket_floor"] = socket_floor
    for clock in ("lockstep", "realtime"):
        for suffix in ("", "_nosec"):
            lp = loop(run, clock, suffix)
            if lp:
                lp["security"] = "off" if suffix else "on"
                res[clock + suffix] = lp
    ip = inproc(run)
    if ip:
        res["inproc"] = ip
    with open(os.path.join(run, "results.json"), "w") as f:
        json.dump(res, f, indent=1)
    rows = table(run, res)
    with open(os.path.join(run, "results.md"), "w") as f:
        f.write("| figure | measured | target | ratio |\n|---|---|---|---|\n")
        for r in rows:
            f.write("| " + " | ".join(r) + " |\n")
    w0 = min(60, max(len(r[0]) for r in rows)) if rows else 10
    w1 = min(70, max(len(r[1]) for r in rows)) if rows else 10
    for r in rows:
        print("{:<{}}  {:<{}}  {:<16}  {}".format(r[0], w0, r[1], w1, r[2], r[3]))
    print("results: " + os.path.join(run, "results.json") + " (table: results.md)")


if __name__ == "__main__":
    main()
