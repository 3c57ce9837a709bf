// The external hybrid vision/force law of docs/METHOD.md §Law (supervisor mode 1), eye-to-hand.
//
// Frames: R the RCM (PSM base), T the tool tip (z along the tool axis, out of the tip), C the camera (OpenCV
// optical: z forward, x right, y down), S the force sensor frame at the tip (X_TS, identity by default). A twist
// is (v, w) [m, rad per tick] of the frame's origin in the frame's axes (frames/frames.hpp).
//
// Per tick, with s, s_d the current and desired features (4 points, centred px), Z, Z_d their depths [m]:
//   L      = interaction matrix (depth choice current / desired / mean; "desired" is (s_d, Z_d))
//   d_S    = C_S (f_d - f_S)                     proportional force mode
//          = z_i u_S before contact, z_r u_S + (z_i - z_r) e_z in contact   integral mode (ForcePhase, HybridState)
//   s*     = s_d - L Ad(X_CS) d_S                (s_d - L d_S when use_sensor_to_camera_transform = false)
//   e      = s* - s,   xi_C = -L^+ e (camera origin, camera axes),   xi_T = Ad(X_TC) xi_C (tip, tool axes)
//   step   = K_T xi_T (gains per tool axis, after the transform)
//          + Ad(X_TS) (0, 0, dz_i, 0, 0, 0)      integral mode only: this tick's increment of z_i, fed forward
//   step   limited (StepLimits; the whole step is scaled), X_RT_next = X_RT * exp(step); then IK.
// u_S is the line-of-sight direction (HybridInput::line_of_sight_C), z_r the offset at which the tool met the
// skin (HybridState::ray_offset_m). With an axis target the tilt is solved apart (HybridInput::use_axis_target).
// Why each term: docs/METHOD.md §Law, §Gain, §Normals ("Depth").
//
// Real-time safety: the constructor validates and may throw std::invalid_argument; Step() uses fixed-size Eigen
// types, allocates nothing, never throws, and returns a status. On failure it outputs hold (zero step,
// X_RT_next = X_RT) and leaves the state unchanged.
#pragma once

#include <limits>

#include "camera/pinhole.hpp"
#include "control/step_limits.hpp"
#include "frames/frames.hpp"

namespace hfv::control {

enum class ForceMode {
  kProportional,  // the report's form: s* = s_d - L Ad(X_CS) C_S (f_d - f_S); C_S = 0 gives vision only
  kIntegral,      // approach, contact detection, integral force action along the tool axis (default)
};

/// Integral mode's phase; z_i (HybridState::offset_m) is the force target's displacement beyond the visual target.
enum class ForcePhase {
  kFree,      ///< z_i = -approach_distance_m: the image law brings the tool that far short of the visual target
  kApproach,  ///< servo error below approach_start_servo_px: z_i grows by approach_speed_mps * tick_s a tick and
              ///< the tool-axis step is capped at that, until contact
  kContact    ///< filtered f_S,z above the contact threshold (from kFree or kApproach), latched until
              ///< HybridState::Reset(): z_i re-anchored to the tool's offset, then dz_i = k_i (f_d - f_S)_z per
              ///< tick, |z_i| <= max_force_offset_m; the image law's step along S z <= contact_axis_track_m
};

const char* ToString(ForcePhase phase);

/// Parameters of the hybrid law; plain struct (filled by the config library). Defaults: DefaultHybridParams().
struct HybridParams {
  frames::Vec6 gain_T = frames::Vec6::Zero();        // K_T per tool axis (vx vy vz wx wy wz) [per tick]
  frames::Vec6 compliance_S = frames::Vec6::Zero();  // diag(C_S) [m/N x3, rad/(N m) x3], proportional mode
  frames::Vec6 f_d_S = frames::Vec6::Zero();         // desired wrench of the tool on the skin, in S [N, N m]
  frames::Pose X_TS = frames::Pose::Identity();      // sensor frame S in the tool frame T
  ForceMode force_mode = ForceMode::kIntegral;
  camera::DepthChoice depth_choice = camera::DepthChoice::kMean;
  double pinv_damping = 0.0;                 // damping of the pseudo-inverses [px/m, px/rad]; 0 = plain
  double tick_s = 0.0;                       // control period [s]
  double approach_distance_m = 0.0;          // creep distance before the visual target [m]
  double approach_speed_mps = 0.0;           // creep speed along the tool axis [m/s]
  double approach_start_servo_px = 0.0;      // servo error RMS below which the creep starts [px]
  double contact_threshold_ratio = 0.0;      // contact when f_S,z > max(ratio f_d,z, min threshold)
  double contact_threshold_min_n = 0.0;      // [N]
  double integral_gain_m_per_n = 0.0;        // k_i: z_i += k_i (f_d - f_S)_z per tick [m/N]
  // In contact, once the tool has gone kStiffnessTravelM into the skin: the integrator's loop gain k_i k is at
  // least this, with k the stiffness measured since the touch, (f_S,z - f_touch) / (z_i - z_t), and k_i raised at
  // most kMaxIntegralGainRaise times. 0: k_i fixed.
  double integral_min_loop_gain = 0.0;
  double max_force_offset_m = 0.0;           // bound on |z_i| [m]
  double contact_axis_track_m = 5e-6;        // in contact, the image law's step along S z is at most this [m/tick]
  double tilt_gain = 0.0;                    // K_tilt of the orientation target [per tick]
  // W = Ad(X_CS) applied to the force displacement (s* = s_d - L Ad(X_CS) d_S). false only for the parity
  // profile ("no W"): the sensor-frame displacement is then used directly as the camera twist, s* = s_d - L d_S.
  bool use_sensor_to_camera_transform = true;
  // Integral mode: the weight of the line of sight before contact (LineOfSightWeight) from the planar fit
  // residual of the spot's quartet: 0 up to line_of_sight_from_px, 1 from line_of_sight_full_px, linear between.
  bool use_line_of_sight = false;
  double line_of_sight_from_px = 0.0;
  double line_of_sight_full_px = 0.0;
  StepLimits limits;
};

/// Travel into the skin after the touch [m] from which the integral mode measures the skin's stiffness.
inline constexpr double kStiffnessTravelM = 3e-4;
/// Largest factor by which integral_min_loop_gain raises integral_gain_m_per_n.
inline constexpr double kMaxIntegralGainRaise = 4.0;
// The largest travel into the skin before the contact's detection that is taken off the line of sight [m].
inline constexpr double kMaxTouchTravelM = 1e-3;

/// The weight of the line of sight in the force target's travel before contact, 0..1: 0 when unused, outside
/// the integral mode, without W, or when the residual is not finite. (Step also falls back to the tool axis when
/// the line runs more than 60 deg from it.)
double LineOfSightWeight(const HybridParams& p, double fit_residual_px);

/// Defaults (values and reasons in hybrid_law.cpp):
///   K_T = 0.3 on every axis; C_S = diag(0, 0, 3e-4 m/N, 0, 0, 0); f_d = (0, 0, 0.5 N, 0, 0, 0);
///   integral force mode, mean depth choice, plain pseudo-inverse; tick 0.033 s; approach 3 mm at 2 mm/s,
///   starting below 1 px servo error; contact above 0.2 f_d (at least 0.05 N); k_i = 2e-4 m/N per tick, loop
///   gain at least 0.08;
///   |z_i| <= 4.8 mm (below the 6 mm marker height minus the 0.8 mm sphere radius); K_tilt = 0.3; W applied;
///   limits 1 mm, 0.02 rad per tick.
HybridParams DefaultHybridParams();

/// Throws std::invalid_argument naming the field, its value and the expected range.
void ValidateHybridParams(const HybridParams& p);

/// The law's state (integral force mode). Reset() at the start of each spot.
struct HybridState {
  ForcePhase phase = ForcePhase::kFree;
  double offset_m = 0.0;  // z_i: force-target displacement beyond the visual target along S z [m]
  double touch_offset_m = 0.0;  // z_i when contact was detected [m]
  double touch_force_n = 0.0;   // f_S,z when contact began [N]
  // z_r, the part of z_i taken along the line of sight in contact: touch_offset_m less the tool's travel into
  // the skin before the contact was detected, 2 (z_2 - z_1) with z_1, z_2 the offsets at which f_S,z rose
  // through half the threshold and the threshold (at most kMaxTouchTravelM; docs/METHOD.md §Normals) [m].
  double ray_offset_m = 0.0;
  // Before contact: the previous tick's tracked offset and f_S,z, and the offset at which f_S,z last rose
  // through half the contact threshold (NaN: not since it was last below a quarter of it) [m, N].
  bool have_previous = false;
  double previous_offset_m = 0.0;
  double previous_force_n = 0.0;
  double half_threshold_offset_m = std::numeric_limits<double>::quiet_NaN();
  bool contact = false;   // contact detected (latched)
  void Reset() { *this = HybridState(); }
};

/// One tick's inputs. All features in centred px (camera::PinholeCamera::ProjectCentred), 4 points in the same
/// order in s and s_d.
struct HybridInput {
  camera::Features s_px = camera::Features::Zero();    // current features
  camera::Depths Z_m = camera::Depths::Ones();         // current depths (z in C) [m]
  camera::Features s_d_px = camera::Features::Zero();  // desired features (tip on the spot)
  camera::Depths Z_d_m = camera::Depths::Ones();       // desired depths [m]
  frames::Vec6 f_S = frames::Vec6::Zero();  // filtered wrench of the tool on the skin, in S [N, N m] (f_z > 0 = push)
  frames::Pose X_RT = frames::Pose::Identity();  // current tool pose in R
  frames::Pose X_RC = frames::Pose::Identity();  // camera pose in R
  // Orientation target: the tilt step (about tool x, y) is K_tilt times the rotation that turns the tool z axis
  // onto axis_target_R, and the image law is solved in least squares for v_x, v_y, v_z, w_z given that tilt
  // (docs/METHOD.md §Law, "Orientation").
  bool use_axis_target = false;
  frames::Vec3 axis_target_R = frames::Vec3::UnitZ();  // desired direction of the tool z axis in R (any length > 0)
  // Integral mode: the camera's line of sight to the spot (camera frame, any length; zero: none) and its weight w
  // 0..1. With r_S the line in S scaled to r_S,z = 1, the force target moves along u_S = e_z + w (r_S - e_z) until
  // contact and along the tool axis from then on; the tool axis alone when the line runs more than 60 deg from it
  // or without W.
  frames::Vec3 line_of_sight_C = frames::Vec3::Zero();
  double line_of_sight_weight = 0.0;
};

/// One tick's outputs.
struct HybridOutput {
  camera::Features s_star_px = camera::Features::Zero();  // s*
  double servo_error_rms_px = 0.0;  // sqrt(mean over the 4 points of |s*_i - s_i|^2) [px]
  double image_error_rms_px = 0.0;  // sqrt(mean over the 4 points of |s_d,i - s_i|^2) [px]
  double force_error_n = 0.0;       // (f_d - f_S)_z [N]
  bool contact = false;             // integral mode: phase == kContact; proportional: f_S,z above the threshold
  ForcePhase phase = ForcePhase::kFree;
  double offset_m = 0.0;            // z_i after the tick (integral mode) or (C_S (f_d - f_S))_z (proportional)
  double stiffness_n_per_m = 0.0;   // integral mode in contact: the stiffness measured since the touch (0: none)
  double integral_gain_m_per_n = 0.0;  // integral mode in contact: the k_i of this tick
  double axis_error_rad = 0.0;      // angle between the tool z axis and the axis target (0 if none)
  bool saturated = false;           // the step was scaled by the limits
  double step_scale = 1.0;          // the scale applied (1 = none)
  frames::Vec6 step_T = frames::Vec6::Zero();         // applied step (tip, tool axes) [m, rad]
  frames::Pose X_RT_next = frames::Pose::Identity();  // new target pose of the tool in R
};

class HybridLaw {
 public:
  HybridLaw(const HybridParams& p, const camera::Intrinsics& intrinsics);  // validates; throws
  const HybridParams& params() const { return p_; }
  const camera::PinholeCamera& camera() const { return camera_; }

  /// One tick: reads `in`, advances `state` (integral mode), writes `out`. Real-time safe.
  LawStatus Step(const HybridInput& in, HybridState* state, HybridOutput* out) const;

 private:
  HybridParams p_;
  camera::PinholeCamera camera_;
};

}  // namespace hfv::control
