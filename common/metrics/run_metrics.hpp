// The per-spot figures of the bar (docs/METHOD.md §Bar), computed from a run's per-tick record of ground truth on
// the true surface and the task's phases; hfv-evaluate uses it for summary.json, and deploy/demo's table shows it.
// Pure computation: no DDS, no files. No figure of the bar comes from what a service says about itself: the task's
// phases only say which spot is current and where an attempt and its retract begin, and the controller's servo
// error is carried through as `servo_error_px_reported`, labelled self-reported, and bounds nothing.
//
// Definitions. f: the sim's true normal force along the true local surface normal at the contact, one sample per
// physics step (1 kHz); a tick's samples are the steps that led to its state and belong to its phase; sample j
// of a tick of n samples lies at the tick's sim time minus (n - 1 - j) steps. f_d: the desired force. A spot's
// ticks: those whose task state names it current (any phase, holds included).
// - attempt: begins at a SERVO tick of the spot whose previous tick was not a SERVO or HOLD tick of the same
//   spot (a new approach after a retract, or the first one); `attempts` counts them.
// - an attempt's contact: from its first sample with f > max(0.1 f_d, 0.05 N) ("first contact") to the
//   attempt's retract (its first RETRACT tick, excluded), or to the first tick that no longer names the spot.
// - bounces: within each attempt's contact, runs of more than 5 consecutive samples (5 ms) with f below that
//   contact force, summed over the attempts (a retried spot's new approach starts from zero: not a bounce).
// - the judged attempt: the spot's last attempt with a contact (the one that stitched, on a sutured spot).
//   Its settled contact: the samples after the last one before the retract with |f - f_d| > 10 % f_d (none such:
//   the whole contact); empty, `settled` = false, when the contact's last sample is outside that band.
//   settle_s: from first contact to the start of the settled contact (when not settled: to the retract);
//   settled_s: the settled contact's length; mean_force_error_n: mean |f - f_d| over its samples.
// - placement_error_mm / placement_mean_mm: the worst / mean, over the ticks whose state lies in the settled
//   contact, of |tip - spot centre| projected onto the spot's true tangent plane (perpendicular to the spot
//   frame's z, the true inward normal there).
// - axis_angle_deg / axis_mean_deg: the worst / mean over the same ticks of the angle between the tip frame's z
//   and the true inward local normal at the tip's closest surface point.
// - image_error_px: at the last tick of the settled contact, RMS over the 4 end-effector landmarks of the
//   distance between their true image (the sim's analytic ellipse centres from the true camera) and their image
//   with the tool exactly in the spot frame, pushed in along its z by the tick's true penetration. No bound.
// - peak_force_n: max f over every spot tick, every phase, holds and retries included; peak_tangential_force_n:
//   the same for the true friction force.
// - normal_camera_error_deg: the angle between the controller's camera estimate of the spot's inward normal
//   (hfv/control_status normal_camera_R, turned into W by the true X_WR) at the tick of the judged attempt's first
//   contact and the spot's true inward normal (z of its true frame X_WS); normal_refined_error_deg: the same for
//   the force-refined target normal_target_R at the contact's last tick (the one before its retract), and
//   normal_refined_samples that status's force-sample count. These are the controller's own estimates graded
//   against the truth; no bound. -1 (and 0 samples) when absent: no judged attempt, or no control status of that
//   tick naming the spot (never taken from another tick).
// - time_to_contact_s: from the judged attempt's first SERVO tick to its first contact; time_to_done_s: from the
//   first tick naming the spot to the first tick whose task state marks it done.
// - ik_failures: spot ticks whose IK status held for an unreachable / non-converged target; holds: hold
//   episodes (rising edges) of the controller's status during the spot's ticks.
// - ticks_judged: the record's ticks in [first_tick, first_tick + ticks_total), each counted once; it must
//   equal ticks_total (the sim's clock ticks of the run), or the run fails the bar whatever its spots did.
// Bar per spot: sutured; contact; settled with settle_s <= 2 s; mean error <= 5 % f_d; peak <= 1.2 f_d; no
// bounce; placement (worst) <= 0.5 mm; axis (worst) <= 5 deg.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"
#include "hfv/report/summary.pb.h"

namespace hfv::metrics {

/// What is known at one tick (ground truth unless the name says otherwise). Phases and spot statuses use the
/// PHASE_* / SPOT_* values of idl/hfv.idl.
struct TickSample {
  std::uint64_t tick = 0;
  double sim_time_s = 0.0;
  std::uint32_t phase = 0;
  int current_spot = -1;
  std::array<std::uint32_t, 16> spot_status{};  // idl kMaxSpots
  std::vector<double> normal_force_n;  ///< the true normal force at each physics step of the tick (1 kHz)
  double step_s = 0.001;
  double peak_tangential_force_n = 0.0;  ///< max of the tick's true friction force
  frames::Vec3 tip_W = frames::Vec3::Zero();
  frames::Vec3 tool_z_W = -frames::Vec3::UnitZ();          ///< the tip frame's z axis in W
  frames::Vec3 tool_x_W = frames::Vec3::UnitX();           ///< the tip frame's x axis in W (its roll)
  frames::Vec3 contact_normal_W = frames::Vec3::UnitZ();   ///< true OUTWARD normal at the tip's closest surface point
  double penetration_m = 0.0;                               ///< true penetration along that normal (0 out of contact)
  std::array<camera::Vec2, 4> ee_image_px{};  ///< true end-effector landmark image (centred px)
  /// A moving endoscope: the true camera pose of the tick's image (else ImageModel::X_WC, the fixed one).
  bool camera_moves = false;
  frames::Pose X_WC = frames::Pose::Identity();
  double servo_error_px_reported = 0.0;       ///< the controller's own status of the tick (self-reported)
  bool controller_holding = false;
  /// The controller's status of this tick arrived (hfv/control_status); the fields below are its normals.
  bool control_reported = false;
  int control_target_spot = -1;                                    ///< the spot the status is about
  frames::Vec3 normal_camera_R_reported = frames::Vec3::Zero();   ///< the camera's inward-normal estimate, R
  frames::Vec3 normal_target_R_reported = frames::Vec3::Zero();   ///< the force-refined target normal, R
  std::uint32_t normal_samples_reported = 0;                       ///< force directions behind the target
  bool ik_failure = false;  ///< IK held: unreachable or not converged
};

struct Bounds {
  double settle_s = 2.0;
  double settle_band_fraction = 0.1;  ///< settled: |f - f_d| <= this x f_d
  double mean_force_error_fraction = 0.05;
  double peak_force_fraction = 1.2;
  double bounce_force_fraction = 0.1;  ///< also the contact force
  double min_contact_force_n = 0.05;   ///< contact / bounce force never below this (f_d = 0 in the parity profile)
  int bounce_samples = 5;              ///< more than this many consecutive samples below the bounce force
  double placement_mm = 0.5;
  double axis_deg = 5.0;
};

/// How the true camera images the end-effector landmarks (for image_error_px).
struct ImageModel {
  camera::Intrinsics intrinsics;
  frames::Pose X_WC = frames::Pose::Identity();
  std::array<frames::Vec3, 4> ee_corners_T{};  ///< landmark sphere centres in the tip frame (true marker height)
  double sphere_radius_m = 0.0;
};

struct RunInfo {
  double f_d_n = 0.5;
  double f_max_n = 3.0;
  std::vector<frames::Pose> X_WS;  ///< true spot frames in visiting order (z the inward normal)
  frames::Pose X_WR = frames::Pose::Identity();  ///< the PSM's RCM frame in W (the controller's normals are in R)
  std::optional<ImageModel> image;  ///< without it image_error_px is not computed (0)
  std::uint64_t first_tick = 0;     ///< the run's first sim clock tick
  std::uint64_t ticks_total = 0;    ///< the sim's clock ticks of the run, from first_tick
  Bounds bounds;
};

/// Figures of every spot (in visiting order) and the totals that follow from the record (sim time, ticks,
/// sutured and meeting-bar counts). The caller fills the run's description (scenario, profile, wall time...).
/// `samples` must be in tick order.
report::RunSummary ComputeSummary(const RunInfo& info, const std::vector<TickSample>& samples);

/// A per-spot table for a terminal (about 110 columns), one line per spot, with the bound violations.
std::string FormatTable(const report::RunSummary& summary);

/// The summary as JSON with the proto field names.
std::string ToJson(const report::RunSummary& summary);

}  // namespace hfv::metrics
