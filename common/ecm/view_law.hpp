// The endoscope's (ECM's) view law: per tick, from the image points of interest (the tool's landmarks, the target
// quartet) and the ECM's joint values, a joint command that keeps those points in a central region of the image
// and the target at a working distance along the optical axis (docs/METHOD.md §The endoscope's view law).
//
// Frames and units: E the ECM's base (its RCM, the chain's base), C the camera (OpenCV axes: z forward along the
// optical axis, x right, y down), the chain's tool frame is C (X_4C is the camera mount). Joints (yaw, pitch,
// insertion, roll) in rad, rad, m, rad; velocities per second. Image points are absolute pixels (u right, v down,
// the top-left pixel's centre at (0, 0)), as camera::PinholeCamera::Project gives them. Depth: z in C [m].
//
// The law (derivation: docs/METHOD.md §The endoscope's view law): the error is how far the bounding box of the
// valid points sticks out of a target rectangle per image axis (a box wider than the rectangle is centred on it)
// and, when the target's depth is known, depth minus working distance; the wanted rates -gain * error go through
// a damped least-squares inverse of A = [L_uv / f ; [0 0 -1 -y x 0] / Z_work] * J_C (L_uv at the target depth,
// or Z_work when unknown; J_C the chain's camera Jacobian in camera axes). Yaw and pitch always, insertion only
// with the depth term, roll never (held). The rate is scaled uniformly to the caps, its change per tick limited
// to acceleration_max * dt, braked so that a joint lands on a limit, and a joint it would push past a limit is
// frozen and the rest re-solved. q_cmd = q + qdot dt.
//
// Modes: EcmViewMode, the first that applies. A hold stops at once (q_cmd = q, the filter state is cleared): the
// jump is bounded by the caps. Motion starts and changes under the acceleration limit.
//
// Preconditions: q within the chain's joint limits (a q outside them is clamped first and the step is taken
// from there); EcmViewInputs::points points to num_points entries (may be null when num_points is 0).
//
// Real-time safety: construction validates (throws std::invalid_argument naming the field) and allocates; Step
// and Reset allocate nothing and never throw.
#pragma once

#include <Eigen/Core>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::ecm {

/// The ECM classic's joints: yaw, pitch, insertion, roll.
inline constexpr int kEcmJoints = 4;
inline constexpr int kYaw = 0;
inline constexpr int kPitch = 1;
inline constexpr int kInsertion = 2;
inline constexpr int kRoll = 3;

using Vec4 = Eigen::Vector4d;

struct EcmViewLawParams {
  /// Central region in which the points must stay: fractions of the image width (u) and height (v), 0 the left /
  /// top image edge, 1 the right / bottom one. Must lie inside the image shrunk by border_margin_px.
  double region_u_min = 0.25;
  double region_u_max = 0.75;
  double region_v_min = 0.25;
  double region_v_max = 0.75;
  /// Wanted depth of the target along the optical axis [m], > 0.
  double working_distance_m = 0.10;
  /// Image hysteresis [px], >= 0: tracking starts when the box sticks out of the region by more than this.
  double deadband_px = 8.0;
  /// Depth hysteresis [m], > 0: tracking starts when |depth - working distance| exceeds this.
  double depth_deadband_m = 0.005;
  /// "About to leave the image" [px], > 0: a valid point closer than this to the image edge.
  double border_margin_px = 32.0;
  /// How far inside the margin a recentre in contact brings the points [px], > 0.
  double recentre_clearance_px = 24.0;
  /// First-order rates of the image and depth errors [1/s], > 0 and < 1 / max_dt_s.
  double image_gain_per_s = 1.5;
  double depth_gain_per_s = 1.5;
  /// Per-joint velocity caps [rad/s, rad/s, m/s, rad/s], each > 0 and strictly below the chain's own cap.
  Vec4 velocity_max = Vec4(0.4, 0.4, 0.05, 0.4);
  /// Per-joint acceleration limits [rad/s^2, rad/s^2, m/s^2, rad/s^2], > 0.
  Vec4 acceleration_max = Vec4(2.0, 2.0, 0.25, 2.0);
  /// Damped least squares: damping starts when the smallest used singular value of A (dimensionless per rad or
  /// per m of joint motion) falls below singular_value_threshold, and reaches damping_max at 0. Both > 0.
  double singular_value_threshold = 0.05;
  double damping_max = 0.05;
  /// With a joint frozen on a limit, the law holds (kBlocked) when the other joints achieve less than this fraction
  /// of the wanted rate of the errors (in [0, 1)); 0 never blocks.
  double blocked_fraction = 0.25;
  /// Longest accepted tick [s], > 0.
  double max_dt_s = 0.2;
};

/// Throws std::invalid_argument naming the field ("EcmViewLawParams.<field>"), its value and what was expected;
/// also when the chain is not a 4-joint R, R, P, R chain or the intrinsics are invalid.
void ValidateEcmViewLawParams(const EcmViewLawParams& params, const kinematics::ChainModel& model,
                              const camera::Intrinsics& intrinsics);

/// One point of interest: absolute pixels, and whether the detector saw it this tick.
struct ImagePoint {
  double u_px = 0.0;
  double v_px = 0.0;
  bool valid = false;
};

struct EcmViewInputs {
  Vec4 q = Vec4::Zero();                  ///< measured ECM joints
  const ImagePoint* points = nullptr;     ///< num_points entries (tool landmarks and target quartet)
  int num_points = 0;                     ///< >= 0
  bool target_depth_known = false;        ///< target_depth_m holds the target's depth (z in C) [m]
  double target_depth_m = 0.0;            ///< used when known, finite and > 0; otherwise the depth term is off
  bool tool_in_contact = false;
  /// Out of contact: true, the points' box is kept in the central region; false (nothing to centre on yet, e.g.
  /// no target quartet seen: centring the tool alone could turn the view away from the target), only inside the
  /// image shrunk by border_margin_px + recentre_clearance_px.
  bool centre_points = true;
  double dt_s = 0.033;                    ///< time to the next tick [s]
};

/// Step's mode, tested in this order: kInvalidInput; kHold without a valid point; in contact kRecentre or
/// kFrozenInContact; out of contact kTrack (or kBlocked) or kHold.
enum class EcmViewMode {
  /// No motion to do: no valid point, or (out of contact, not tracking) the box within deadband_px of the region
  /// and |depth error| <= depth_deadband_m. q_cmd = q.
  kHold,
  /// Out of contact: starts when the box sticks out of the region by more than deadband_px or |depth error| >
  /// depth_deadband_m, aims at the region shrunk by deadband_px, and ends once the box is within deadband_px / 2
  /// of that target and |depth error| <= depth_deadband_m / 2.
  kTrack,
  kFrozenInContact,  ///< in contact and no point within border_margin_px of the image edge: q_cmd = q exactly
  /// In contact, a valid point within border_margin_px of the image edge (or a recentre not done): only the image
  /// term, towards the image shrunk by border_margin_px + recentre_clearance_px, until the box is within
  /// recentre_clearance_px / 2 of that; depth and insertion untouched.
  kRecentre,
  /// Instead of kTrack: a joint is frozen on a limit and the others achieve less than blocked_fraction of the
  /// wanted error rate. q_cmd = q.
  kBlocked,
  kInvalidInput,     ///< q not finite, or dt not in (0, max_dt_s]: no motion (EcmViewOutcome::command_valid)
};
const char* ToString(EcmViewMode mode);

struct EcmViewOutcome {
  EcmViewMode mode = EcmViewMode::kInvalidInput;
  /// False only when there is no finite command to give (kInvalidInput before any good tick): send nothing.
  /// On kInvalidInput with a command, q_cmd is the last command given.
  bool command_valid = false;
  Vec4 q_cmd = Vec4::Zero();     ///< within the joint limits; |q_cmd - q| <= velocity_max dt per joint
  Vec4 qdot_cmd = Vec4::Zero();  ///< (q_cmd - q) / dt
  int num_valid_points = 0;
  /// The error acted on (or that decided the hold): bounding box minus target rectangle per axis [px] (positive:
  /// the box is right of / below it); zero when inside.
  Eigen::Vector2d image_error_px = Eigen::Vector2d::Zero();
  bool depth_used = false;       ///< the depth term was evaluated (target depth known and valid)
  double depth_error_m = 0.0;    ///< target depth - working distance (0 when not used)
  double min_border_distance_px = 0.0;  ///< of the valid points to the image edge (0 when none)
  bool near_border = false;      ///< some valid point within border_margin_px
  bool limit_active = false;     ///< a joint was braked or frozen at a joint limit this tick
  bool damped = false;           ///< the least squares used damping (near a singularity)
  /// With a joint frozen on a limit: the fraction of the wanted error rate the other joints achieve (else 1).
  double achieved_fraction = 1.0;
};

class EcmViewLaw {
 public:
  /// Validates (ValidateEcmViewLawParams) and copies the model; throws std::invalid_argument.
  EcmViewLaw(const kinematics::ChainModel& model, const camera::Intrinsics& intrinsics,
             const EcmViewLawParams& params);

  /// One tick. Real-time safe.
  EcmViewOutcome Step(const EcmViewInputs& in);

  /// Forgets the mode latches, the filter state and the last command. Real-time safe.
  void Reset();

  const EcmViewLawParams& params() const { return params_; }
  const kinematics::ChainModel& model() const { return model_; }

 private:
  struct Rect {
    double u0, u1, v0, v1;  // absolute px
  };
  struct PointBox {  // the valid points' bounding box [px] and their least distance to the image edge
    double u0 = 0.0, u1 = 0.0, v0 = 0.0, v1 = 0.0;
    double border = 0.0;
    int n_valid = 0;
  };
  EcmViewOutcome Hold(EcmViewOutcome out, const Vec4& q, EcmViewMode mode);
  PointBox BoxOf(const EcmViewInputs& in) const;
  // The mode latches (tracking, recentring) and the image error; false: hold (out->mode says which).
  bool ChooseMode(const EcmViewInputs& in, const PointBox& box, bool depth_ok, EcmViewOutcome* out,
                  bool* use_depth);
  // A (rows u / fx, v / fy, Z / Z_work; columns joints) at the box centre, and the wanted rates r.
  void TaskJacobian(const Vec4& q, const PointBox& box, bool depth_ok, double target_depth_m,
                    const EcmViewOutcome& out, Eigen::Matrix<double, 3, kEcmJoints>* A, Eigen::Vector3d* r);
  // The rates of the active joints, freezing (in `active`) each joint the solution pushes past its limit.
  Vec4 RatesWithinLimits(const Vec4& q, const Eigen::Matrix<double, 3, kEcmJoints>& A, const Eigen::Vector3d& r,
                         bool use_depth, bool active[kEcmJoints], EcmViewOutcome* out) const;
  // Caps, the acceleration limit from the last tick's rate, and braking before a limit.
  Vec4 ShapeRates(const Vec4& q, Vec4 qdot_d, const bool active[kEcmJoints], double dt, EcmViewOutcome* out) const;
  // Joint rate for the wanted normalised rates r (rows u, v, depth) with the given rows / columns in use.
  Vec4 SolveRates(const Eigen::Matrix<double, 3, kEcmJoints>& A, const Eigen::Vector3d& r, bool use_depth,
                  const bool active[kEcmJoints], bool* damped) const;

  kinematics::ChainModel model_;
  camera::PinholeCamera camera_;
  EcmViewLawParams params_;
  kinematics::ChainData chain_;
  Rect region_{};        // the central region
  Rect track_target_{};  // the region shrunk by deadband_px
  Rect recentre_target_{};  // the image shrunk by border_margin_px + recentre_clearance_px
  // State between ticks.
  bool tracking_ = false;
  bool recentring_ = false;
  Vec4 qdot_prev_ = Vec4::Zero();
  bool have_command_ = false;
  Vec4 last_q_cmd_ = Vec4::Zero();
};

}  // namespace hfv::ecm
