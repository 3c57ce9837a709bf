// The per-spot figures of MISSION §9, computed from a run's per-tick record of ground truth and the task's
// phases. Used by hfv-evaluate (live, for deploy/demo's summary.json) and by the end-to-end test (from the
// recording). Pure computation: no DDS, no files.
//
// Definitions (f: the sim's true normal force, 1 kHz; f_d: the desired force; spot i's ticks: those whose task
// state names spot i as current):
// - first contact: the first 1 kHz sample of spot i's SERVO/CONTACT_DWELL ticks with f >= max(0.1 f_d, 0.05 N);
//   time_to_contact_s from the first SERVO tick of the spot to it; touchdown = the tick of first contact.
// - dwell: the last task.dwell_s seconds of the last contiguous run of CONTACT_DWELL ticks of spot i (the window
//   the supervisor judged before stitching; the whole run if it is shorter or dwell_window_s is 0);
//   mean_force_error_n = mean |f - f_d| over its 1 kHz samples; servo_error_px and placement (tip to spot
//   centre, in the skin plane x-y of W) at its last tick.
// - peak_force_n: max f over spot i's SERVO, CONTACT_DWELL, STITCH and RETRACT ticks.
// - bounces: after first contact, while SERVO or CONTACT_DWELL, runs of more than 5 consecutive samples (5 ms)
//   with f < 0.1 f_d.
// - axis_angle_deg: angle between the tip frame's z axis and the inward skin normal (-z_W) at touchdown.
// - ik_failures: spot i's ticks whose IK status held for an unreachable / non-converged target; holds: hold
//   episodes (rising edges) of the controller's status during spot i.
// - time_to_done_s: from the first tick naming spot i to the first tick whose task state marks it done.
// Bar: mean error <= 5 % f_d, peak <= 1.2 f_d, no bounce, servo error <= 0.5 px, placement <= 0.5 mm,
// axis <= 5 deg, sutured.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "frames/frames.hpp"
#include "hfv/report/summary.pb.h"

namespace hfv::metrics {

/// What is known at one tick. Phases and spot statuses use the PHASE_* / SPOT_* values of idl/hfv.idl.
struct TickSample {
  std::uint64_t tick = 0;
  double sim_time_s = 0.0;
  std::uint32_t phase = 0;
  int current_spot = -1;
  std::array<std::uint32_t, 8> spot_status{};
  std::vector<double> normal_force_n;  ///< the true force at each physics step of the tick (1 kHz)
  double step_s = 0.001;
  frames::Vec3 tip_W = frames::Vec3::Zero();
  frames::Vec3 tool_z_W = -frames::Vec3::UnitZ();
  double servo_error_px = 0.0;  ///< controller status of the tick
  bool controller_holding = false;
  bool ik_failure = false;      ///< IK held: unreachable or not converged
};

struct Bounds {
  double mean_force_error_fraction = 0.05;
  double peak_force_fraction = 1.2;
  double bounce_force_fraction = 0.1;
  double min_contact_force_n = 0.05;  ///< contact / bounce force never below this (f_d = 0 in the parity profile)
  int bounce_samples = 5;  ///< more than this many consecutive samples below the bounce force
  double servo_error_px = 0.5;
  double placement_mm = 0.5;
  double axis_deg = 5.0;
};

struct RunInfo {
  double f_d_n = 0.5;
  double f_max_n = 3.0;
  std::vector<frames::Vec3> spot_centres_W;  ///< in visiting order
  double dwell_window_s = 0.0;               ///< task.dwell_s: the dwell judged; 0: the whole dwell run
  Bounds bounds;
};

/// Figures of every spot (in visiting order) and the totals that follow from the record (sim time, ticks,
/// sutured and meeting-bar counts). The caller fills the run's description (scenario, profile, wall time...).
/// `samples` must be in tick order.
report::RunSummary ComputeSummary(const RunInfo& info, const std::vector<TickSample>& samples);

/// A per-spot table for a terminal, one line per spot, with the bound violations.
std::string FormatTable(const report::RunSummary& summary);

/// The summary as JSON with the proto field names.
std::string ToJson(const report::RunSummary& summary);

}  // namespace hfv::metrics
