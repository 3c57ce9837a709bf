// hfv-sim as a process: the Bullet world (world.hpp), the endoscope renderer (render/render.hpp, fed by
// scene_view.hpp) and the DDS topics around them, in the two clock modes of docs/METHOD.md §Tick.
//
// lockstep (deterministic): the sim owns the clock. For tick n = 0, 1, ...:
//   1. publish state(n), all with header tick n: hfv/clock, PSM1/measured_js, PSM1/measured_cp, PSM1/raw_cf
//      (the true contact wrench samples of the steps that led to state n, one batched message), ECM/image_raw,
//      hfv/ground_truth, hfv/sim_status, hfv/heartbeat;
//   2. wait for PSM1/servo_jp with header tick n (commands of an earlier tick are dropped and counted);
//   3. apply it (the setpoint is interpolated across the tick's physics steps) and run steps_per_tick steps.
//   If the command does not come within sim.lockstep_wall_timeout_s of wall time, the tick runs without one
//   (the command watchdog then holds the latched pose once sim.watchdog_s of sim time has passed), and the
//   sim keeps advancing sim time at wall pace (one tick per tick period) until a command of the current tick
//   arrives, so a fault is visible in sim time. Before tick 0 it waits for the heartbeats of the services
//   named by --await (state other than STARTING) and for its matching endpoints, so nobody misses tick 0.
// realtime: free-running on CLOCK_MONOTONIC: physics and PSM1/measured_js at 1 / physics_step_s, the raw
//   wrench batched per tick, the camera at camera.rate_hz; the newest command is applied when it arrives.
//   After a stall (e.g. SIGSTOP) the schedule restarts from now (the clock slips, counted) instead of
//   bursting to catch up.
//
// Stamps: lockstep header.stamp_ns = sim time; realtime = CLOCK_MONOTONIC (steady_clock) at publication.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "service/service.hpp"

namespace hfv::sim {

struct SimRunOptions {
  std::vector<std::string> await_services;  ///< lockstep: heartbeats to wait for before tick 0
  double await_timeout_s = 120.0;           ///< give up (exit 1) if they are not all there by then
  std::int64_t max_ticks = -1;              ///< stop after this many ticks (-1: run until SIGINT/SIGTERM)
  bool publish_images = true;
};

/// Builds everything from the resolved config (throws config::ConfigError / std::invalid_argument /
/// dds::DdsError at start) and runs until stopped or max_ticks. Returns the process exit code.
int RunSim(const service::Startup& startup, const SimRunOptions& options);

}  // namespace hfv::sim
