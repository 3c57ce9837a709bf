// hfv-monitor: watch a live hfv system from beside it (like `ros2 topic`), through DDS only.
//
//   hfv-monitor [--domain N] [--clock lockstep|realtime] [--profiles FILE] COMMAND ...
//     list   [--duration S]                     topics seen in discovery: type, writers and readers with the
//                                               processes behind them (participant name, pid from hfv/heartbeat)
//     echo   TOPIC [--once] [--csv] [--count N] [--duration S]
//                                               decoded samples, field names from the wire IDL
//     hz     TOPIC [--count N] [--duration S]   rate, min/max period, jitter (std of the period)
//     delay  TOPIC [--count N] [--duration S]   source stamp -> reception latency percentiles (realtime:
//                                               header.stamp_ns vs CLOCK_MONOTONIC; lockstep, where stamps are
//                                               sim time: the DDS source timestamp vs CLOCK_REALTIME)
//     status [--count FRAMES] [--duration S] [--period-ms MS] [--plain]
//                                               dashboard: task phase and spot colours (hfv/task_state), force
//                                               and servo error (hfv/control_status), each service's health,
//                                               restarts and deadline misses (hfv/heartbeat), sim clock and
//                                               holds (hfv/sim_status), topic rates
//     info   TOPIC [--duration S]               type, QoS class and profile, each writer and reader with its
//                                               discovered QoS, process (participant name, pid) and host
//     bw     TOPIC [--count N] [--duration S]   bytes per second, mean and largest sample
//     pub    tare|pause|resume|skip|abort [--yes] [--timeout S]
//                                               an operator request: tare on hfv/force_tare (hfv-force), the
//                                               others on hfv/operator (hfv-supervisor, which journals each one
//                                               and acts on it). pause/resume/skip/abort move the arm: they ask
//                                               "[y/N]" on a terminal, need --yes without one. Waits for the
//                                               reader and its acknowledgement (exit 1 without).
// Every command ends by itself after --count / --duration (scripts, tests) or runs until SIGINT/SIGTERM.
// The participant is the loopback-only hfv one (name "hfv-monitor"); its readers use the topic's QoS class in
// the clock mode given by --clock or, without it, the running system's (hfv/clock's mode; realtime if no clock
// within 2 s), history widened. --domain defaults to the environment variable HFV_DOMAIN_ID (else 0). Exit codes: 0 ok, 1 nothing received / failure,
// 2 bad command line (or a motion request not confirmed).
#pragma once

#include <string>
#include <vector>

namespace hfv::monitor {

int Main(const std::vector<std::string>& args);

}  // namespace hfv::monitor
