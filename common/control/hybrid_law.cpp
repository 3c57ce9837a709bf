#include "control/hybrid_law.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

#include "camera/pseudo_inverse.hpp"

namespace hfv::control {

using frames::Mat6;
using frames::Pose;
using frames::Vec3;
using frames::Vec6;

const char* ToString(ForcePhase phase) {
  switch (phase) {
    case ForcePhase::kFree:
      return "free";
    case ForcePhase::kApproach:
      return "approach";
    case ForcePhase::kContact:
      return "contact";
  }
  return "unknown";
}

HybridParams DefaultHybridParams() {
  HybridParams p;
  // K_T = 0.3 per tick on every axis: with a converged IK each tick the image error falls by 0.7 per tick (95 % in
  // 8 ticks, 0.27 s), fast against the 30 Hz vision, yet a feature-noise jitter of only 0.3x noise in the step.
  // In integral mode K_z only tracks the force target (the force loop is the integrator); in proportional mode it
  // enters g = K_z (1 + C_z k).
  p.gain_T << 0.3, 0.3, 0.3, 0.3, 0.3, 0.3;
  // C_S = diag(0, 0, C_z, 0, 0, 0): force control along the tool axis only (docs/METHOD.md §Law; the report's lateral
  // compliance turns skin friction into cm steps). C_z = 3e-4 m/N is the largest that keeps the proportional
  // mode's g = K_z (1 + C_z k) <= 0.5 (peak <= 1.2 f_d) up to k = 2000 N/m with K_z = 0.3; its steady force is
  // then only 0.06-0.38 f_d over 200-2000 N/m, which is why the integral mode is the default.
  p.compliance_S << 0.0, 0.0, 3e-4, 0.0, 0.0, 0.0;
  // f_d = 0.5 N along the tool axis: skin closure forces are 0.5-3 N (docs/METHOD.md §Facts).
  p.f_d_S << 0.0, 0.0, 0.5, 0.0, 0.0, 0.0;
  p.X_TS = Pose::Identity();  // the sensor frame is the tip frame (z along the tool axis, out of the tip)
  p.force_mode = ForceMode::kIntegral;  // a proportional law cannot hold f_d +-5 % over 200-2000 N/m
  // Mean of L(s, Z) and L(s_d, Z_d): the best-behaved IBVS choice, and it makes s* = s_d - L d a second-order
  // (trapezoidal) approximation of the displaced image.
  p.depth_choice = camera::DepthChoice::kMean;
  // Plain pseudo-inverse: 4 points at 0.05-0.15 m give a full-rank L; the weakly observable tilt is taken from the
  // orientation target rather than damped.
  p.pinv_damping = 0.0;
  p.tick_s = 0.033;                  // 33 physics steps of 1 ms (docs/METHOD.md §Tick)
  p.approach_distance_m = 3e-3;      // docs/METHOD.md §Gain: slow approach over the last 3 mm before the visual target
  p.approach_speed_mps = 2e-3;       // <= 2 mm/s: 66 um per tick, 0.13 N per tick at 2000 N/m
  p.approach_start_servo_px = 1.0;   // ~0.12 mm at 0.1 m: the tool is at the approach start before it creeps
  p.contact_threshold_ratio = 0.2;   // contact: filtered force above 0.2 f_d (docs/METHOD.md §Gain)
  p.contact_threshold_min_n = 0.05;  // never below ~2 sigma of the sensor noise (0.02-0.05 N), e.g. if f_d = 0
  // k_i = 2e-4 m/N per tick: integrator loop gain k_i k = 0.04-0.4 over 200-2000 N/m, settling in 1-5 s without
  // overshoot even with a 10-20 Hz force filter (docs/METHOD.md §Gain).
  p.integral_gain_m_per_n = 2e-4;
  // A loop gain of at least 0.08 (a time constant of about 12 ticks, 0.4 s): below 400 N/m k_i = 2e-4 gives less
  // (0.04 at 200 N/m, 0.8 s), and a soft skin then settles in about 2 s. Not more: the tool must have turned to
  // the force-refined normal before the force settles (the axis is judged over the settled contact), and the
  // refinement needs a tip that does not slide; with 0.15 a 500 N/m skin settled before a 10 deg camera normal
  // error was turned out.
  p.integral_min_loop_gain = 0.08;
  // 4.8 mm, between two bounds:
  // - below marker height - sphere radius = 6 - 0.8 = 5.2 mm: if contact is never detected the creep stops here,
  //   and with the visual target on the surface the landmark spheres stay 0.4 mm above the skin instead of
  //   ending under it (8 mm did not; the configuration library checks max_force_offset_m < marker_height_m -
  //   sphere_radius_m);
  // - above the largest offset the bar needs: a +2 mm height error (visual target 2 mm above the skin) plus
  //   f_d / k_min = 0.5 N / 200 N/m = 2.5 mm of penetration = 4.5 mm (at 4 mm the force at 200 N/m would stop at
  //   0.4 N: HybridLaw.HeightErrorHybridHoldsVisionOnlyMisses);
  // and >= approach_distance_m (3 mm, ValidateHybridParams) so that the creep can pass the visual target.
  p.max_force_offset_m = 4.8e-3;
  p.tilt_gain = 0.3;  // same rate as the image law
  p.use_sensor_to_camera_transform = true;  // W = Ad(X_CS) on the force displacement (docs/METHOD.md §Law)
  p.limits = DefaultStepLimits();
  return p;
}

namespace {
[[noreturn]] void Fail(const std::string& field, double value, const std::string& expected) {
  std::ostringstream os;
  os << "hybrid law: " << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(os.str());
}
void CheckRange(const std::string& field, double value, double lo, double hi) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    std::ostringstream range;
    range << "in [" << lo << ", " << hi << "]";
    Fail(field, value, range.str());
  }
}
void CheckPositive(const std::string& field, double value) {
  if (!std::isfinite(value) || value <= 0.0) Fail(field, value, "finite and > 0");
}
}  // namespace

void ValidateHybridParams(const HybridParams& p) {
  for (int i = 0; i < 6; ++i) {
    // A converged IK makes a per-tick gain above 2 unstable; allow up to 2 so that loop-gain studies can use it.
    CheckRange("gain_T[" + std::to_string(i) + "]", p.gain_T[i], 0.0, 2.0);
    CheckRange("compliance_S[" + std::to_string(i) + "]", p.compliance_S[i], 0.0, 10.0);
    CheckRange("f_d_S[" + std::to_string(i) + "]", p.f_d_S[i], -100.0, 100.0);
  }
  if (!frames::IsValidPose(p.X_TS)) Fail("X_TS", p.X_TS.matrix().norm(), "a finite rigid transform");
  CheckRange("pinv_damping", p.pinv_damping, 0.0, 1e6);
  CheckPositive("tick_s", p.tick_s);
  CheckPositive("approach_distance_m", p.approach_distance_m);
  CheckPositive("approach_speed_mps", p.approach_speed_mps);
  CheckPositive("approach_start_servo_px", p.approach_start_servo_px);
  CheckRange("contact_threshold_ratio", p.contact_threshold_ratio, 0.0, 1.0);
  CheckRange("contact_threshold_min_n", p.contact_threshold_min_n, 0.0, 100.0);
  CheckRange("integral_gain_m_per_n", p.integral_gain_m_per_n, 0.0, 1e-2);
  CheckRange("integral_min_loop_gain", p.integral_min_loop_gain, 0.0, 0.5);
  CheckPositive("max_force_offset_m", p.max_force_offset_m);
  if (p.max_force_offset_m < p.approach_distance_m)
    Fail("max_force_offset_m", p.max_force_offset_m, ">= approach_distance_m");
  CheckRange("tilt_gain", p.tilt_gain, 0.0, 1.0);
  if (p.force_mode == ForceMode::kIntegral && !(p.f_d_S[2] > 0.0))
    Fail("f_d_S[2]", p.f_d_S[2], "> 0 in the integral force mode (it regulates the push along the tool axis)");
  if (p.use_line_of_sight) {
    CheckRange("line_of_sight_from_px", p.line_of_sight_from_px, 0.0, 10.0);
    CheckRange("line_of_sight_full_px", p.line_of_sight_full_px, 0.0, 10.0);
    if (!(p.line_of_sight_full_px > p.line_of_sight_from_px))
      Fail("line_of_sight_full_px", p.line_of_sight_full_px, "> line_of_sight_from_px");
  }
  ValidateStepLimits(p.limits, "hybrid law");
}

double LineOfSightWeight(const HybridParams& p, double fit_residual_px) {
  // The law takes the line of sight in the integral mode with W only.
  if (!p.use_line_of_sight || p.force_mode != ForceMode::kIntegral || !p.use_sensor_to_camera_transform ||
      !std::isfinite(fit_residual_px)) {
    return 0.0;
  }
  return std::clamp((fit_residual_px - p.line_of_sight_from_px) / (p.line_of_sight_full_px - p.line_of_sight_from_px),
                    0.0, 1.0);
}

HybridLaw::HybridLaw(const HybridParams& p, const camera::Intrinsics& intrinsics) : p_(p), camera_(intrinsics) {
  ValidateHybridParams(p_);
}

namespace {

double Rms4(const camera::Features& e) { return std::sqrt(e.squaredNorm() / 4.0); }

bool InputsFinite(const HybridInput& in) {
  if (!in.s_px.allFinite() || !in.s_d_px.allFinite() || !in.Z_m.allFinite() || !in.Z_d_m.allFinite() ||
      !in.f_S.allFinite())
    return false;
  if ((in.Z_m.array() <= camera::kMinDepth_m).any() || (in.Z_d_m.array() <= camera::kMinDepth_m).any()) return false;
  if (!frames::IsValidPose(in.X_RT) || !frames::IsValidPose(in.X_RC)) return false;
  if (in.use_axis_target && (!in.axis_target_R.allFinite() || in.axis_target_R.norm() < 1e-9)) return false;
  return true;
}

// Rotation (axis-angle, tool axes; zero z component) that takes the tool z axis onto a_T.
Vec3 TiltToward(const Vec3& a_T, double* angle_rad) {
  const Vec3 z = Vec3::UnitZ();
  const Vec3 a = a_T.normalized();
  const Vec3 c = z.cross(a);
  const double s = c.norm();
  const double angle = std::atan2(s, z.dot(a));
  *angle_rad = angle;
  if (s < 1e-12) return angle < 1.0 ? Vec3::Zero() : Vec3(angle, 0.0, 0.0);  // aligned, or opposite: any tilt axis
  return angle * c / s;
}

// The image-law solver of one tick: the tip twist, tool axes, that removes an image error e. Built from the tick's
// interaction matrix; with the orientation target, the 4 free components around the applied tilt.
class ImageSolver {
 public:
  ImageSolver(const HybridParams& p, const Mat6& Ad_TC) : p_(p), Ad_TC_(Ad_TC) {}

  // The Jacobians of this tick (kIllConditioned when a pseudo-inverse fails).
  LawStatus Prepare(const HybridInput& in, const camera::Mat86& L, const Pose& X_CT) {
    use_axis_ = in.use_axis_target;
    if (use_axis_) {
      const Vec3 a_T = in.X_RT.linear().transpose() * in.axis_target_R;
      w_tilt_ = TiltToward(a_T, &axis_error_);
      const camera::Mat86 J = L * frames::Adjoint(X_CT);  // delta s = -J xi_T
      Eigen::Matrix<double, 8, 4> J_free;
      J_free << J.col(0), J.col(1), J.col(2), J.col(5);
      J_tilt_ << J.col(3), J.col(4);
      if (camera::PseudoInverseT<8, 4>(J_free, p_.pinv_damping, &Jf_pinv_) != camera::PinvStatus::kOk) {
        return LawStatus::kIllConditioned;
      }
    } else if (camera::PseudoInverse(L, p_.pinv_damping, &L_pinv_) != camera::PinvStatus::kOk) {
      return LawStatus::kIllConditioned;
    }
    return LawStatus::kOk;
  }

  // The gained step K xi_T for the error e (before the force feed-forward and the limits); unit: the unit-gain
  // twist (K = 1, full tilt), i.e. the whole remaining motion.
  // With the orientation target the tilt step actually applied is K_tilt w_tilt; the free components remove the
  // image error at their own gains and compensate, in least squares, the feature change of that applied tilt:
  //   step_free = K_free (-J_free^+ e) - J_free^+ J_tilt (K_tilt w_tilt),
  // so that the predicted feature change of the step, projected on the range of J_free, is K_free's image-law
  // target whatever K_tilt (equal to the former K (-J_free^+ (e + J_tilt w_tilt)) when K_tilt = K).
  Vec6 operator()(const camera::Features& e, bool unit = false) const {
    const Vec6 gain = unit ? Vec6(Vec6::Ones()) : p_.gain_T;
    Vec6 step_T;
    if (use_axis_) {
      const Eigen::Vector2d tilt_applied = (unit ? 1.0 : p_.tilt_gain) * w_tilt_.head<2>();
      Eigen::Vector4d gain_free;
      gain_free << gain(0), gain(1), gain(2), gain(5);
      const Eigen::Vector4d step_free = gain_free.cwiseProduct(-Jf_pinv_ * e) - Jf_pinv_ * (J_tilt_ * tilt_applied);
      step_T << step_free(0), step_free(1), step_free(2), tilt_applied(0), tilt_applied(1), step_free(3);
    } else {
      step_T = gain.cwiseProduct(Ad_TC_ * (-L_pinv_ * e));  // xi_C = -L^+ e at the camera origin; xi_T = Ad(X_TC) xi_C
    }
    return step_T;
  }

  double axis_error_rad() const { return axis_error_; }

 private:
  const HybridParams& p_;
  const Mat6& Ad_TC_;
  bool use_axis_ = false;
  Vec3 w_tilt_ = Vec3::Zero();
  double axis_error_ = 0.0;
  camera::Mat68 L_pinv_;
  Eigen::Matrix<double, 4, 8> Jf_pinv_;
  Eigen::Matrix<double, 8, 2> J_tilt_;
};

// What one force mode makes of a tick: the step (before the limits), s* and the next state.
struct ForceStep {
  Vec6 step;
  camera::Features s_star;
  HybridState next;
};

// The tick's frames and the force threshold, shared by both force modes.
struct TickContext {
  const HybridParams& p;
  const HybridInput& in;
  const camera::Mat86& LW;  // feature change of a sensor-frame displacement (with or without W)
  const Pose& X_CS;
  const Mat6& Ad_TS;
  const Mat6& Ad_ST;
  const ImageSolver& solve;
  double f_z, f_d_z, threshold;
};

// Proportional mode (the report's form): d_S = C_S (f_d - f_S), s* = s_d - LW d_S.
ForceStep ProportionalStep(const TickContext& c, const HybridState& state) {
  ForceStep r{Vec6::Zero(), camera::Features::Zero(), state};
  const Vec6 d_S = c.p.compliance_S.cwiseProduct(c.p.f_d_S - c.in.f_S);
  r.s_star = c.in.s_d_px - c.LW * d_S;
  r.step = c.solve(r.s_star - c.in.s_px);
  r.next.contact = c.f_z > c.threshold;
  r.next.phase = r.next.contact ? ForcePhase::kContact : ForcePhase::kFree;
  r.next.offset_m = d_S(2);
  return r;
}

// The direction of z_i before contact: the tool axis turned toward the line of sight, with a unit z component.
Vec3 OffsetDirection(const TickContext& c) {
  Vec3 r_S = Vec3::UnitZ();
  const double w = std::clamp(c.in.line_of_sight_weight, 0.0, 1.0);
  if (c.p.use_sensor_to_camera_transform && w > 0.0 && c.in.line_of_sight_C.norm() > 0.0) {
    const Vec3 r = c.X_CS.linear().transpose() * c.in.line_of_sight_C.normalized();
    if (r.z() > 0.5) r_S = Vec3::UnitZ() + w * (r / r.z() - Vec3::UnitZ());
  }
  return r_S;
}

// The integral mode's force target: s* for an offset z_i; in contact, z_r (the offset at which the skin was met)
// is taken along r_S = u_S and the rest along the tool axis.
struct ForceTarget {
  const TickContext& c;
  Vec3 r_S;
  camera::Features SStarAt(double offset, double ray, bool contact) const {
    const double on_ray = contact ? ray : offset;
    Vec6 d = Vec6::Zero();
    d.head<3>() = on_ray * r_S + (offset - on_ray) * Vec3::UnitZ();
    return c.in.s_d_px - c.LW * d;
  }
};

// The offset at which f_S,z crossed `level` since the previous tick (linear between the two ticks); the tracked
// offset when it did not rise through it.
double CrossingOffset(const TickContext& c, const HybridState& state, double offset_track, double level) {
  if (!state.have_previous || !(state.previous_force_n < level) || !(c.f_z > state.previous_force_n)) {
    return offset_track;
  }
  const double a = (level - state.previous_force_n) / (c.f_z - state.previous_force_n);
  return state.previous_offset_m + std::clamp(a, 0.0, 1.0) * (offset_track - state.previous_offset_m);
}

// At the contact's detection: the travel into the skin since it was met, past the threshold's crossing and
// f_c / k before it (2 (z_2 - z_1)), within [0, kMaxTouchTravelM].
double TravelBeforeDetection(const TickContext& c, const HybridState& state, double offset_track) {
  double travel_in = 0.0;
  const double z_2 = CrossingOffset(c, state, offset_track, c.threshold);
  const double z_1 = state.half_threshold_offset_m;
  if (std::isfinite(z_1) && z_2 >= z_1) travel_in = (offset_track - z_2) + 2.0 * (z_2 - z_1);
  return std::clamp(travel_in, 0.0, kMaxTouchTravelM);
}

// Before contact: records the force's rise (the previous tick, the half-threshold crossing) in `next`, for the
// travel into the skin at the touch.
void RecordForceRise(const TickContext& c, const HybridState& state, double offset_track, HybridState* next) {
  if (c.f_z < 0.25 * c.threshold) next->half_threshold_offset_m = std::numeric_limits<double>::quiet_NaN();
  if (c.f_z >= 0.5 * c.threshold && state.have_previous && state.previous_force_n < 0.5 * c.threshold) {
    next->half_threshold_offset_m = CrossingOffset(c, state, offset_track, 0.5 * c.threshold);
  }
  next->have_previous = true;
  next->previous_offset_m = offset_track;
  next->previous_force_n = c.f_z;
}

// In contact: this tick's k_i, raised so that k_i k reaches integral_min_loop_gain once the stiffness k is measured
// (from kStiffnessTravelM past the touch); writes the figures to `o`.
double IntegralGain(const TickContext& c, const HybridState& state, bool was_contact, double offset_track,
                    double touch, HybridOutput* o) {
  double k_i = c.p.integral_gain_m_per_n;
  const double travel = offset_track - touch;  // the force target's travel into the skin since the touch
  if (was_contact && travel >= kStiffnessTravelM) {
    const double k = (c.f_z - state.touch_force_n) / travel;
    if (k > 0.0) {
      o->stiffness_n_per_m = k;
      if (c.p.integral_min_loop_gain > 0.0) {
        k_i = std::clamp(c.p.integral_min_loop_gain / k, k_i, kMaxIntegralGainRaise * k_i);
      }
    }
  }
  o->integral_gain_m_per_n = k_i;
  return k_i;
}

// The step from the tracked twist xi_track and this tick's increment dz of z_i (fed forward along dir_S): in
// contact the image law's share of the tool axis is slow, in the approach the creep caps the motion into the skin.
Vec6 IntegralFeedForward(const TickContext& c, Vec6 xi_track, double dz, const Vec3& dir_S, bool in_contact,
                         bool was_contact, bool approach) {
  const double dz_creep = c.p.approach_speed_mps * c.p.tick_s;
  Vec6 d_ff = Vec6::Zero();
  d_ff.head<3>() = dz * dir_S;
  if (in_contact && was_contact) {
    // In contact the image law's share of the tool axis is slow (contact_axis_track_m a tick at most): it
    // would press the tool in or draw it out as fast as s* moves (the tool turning toward the refined normal,
    // the touch-plane correction), and a stiff skin turns tens of micrometres into force peaks. The force
    // loop's own increment is not limited by it.
    Vec6 xi_S = c.Ad_ST * xi_track;
    xi_S(2) = std::clamp(xi_S(2), -c.p.contact_axis_track_m, c.p.contact_axis_track_m);
    xi_track = c.Ad_TS * xi_S;
  }
  Vec6 step = xi_track + c.Ad_TS * d_ff;
  if (approach) {
    // Creep: at most approach_speed along the tool axis, into the skin.
    const double along = (c.Ad_ST * step)(2);
    if (along > dz_creep) {
      Vec6 excess = Vec6::Zero();
      excess.head<3>() = (along - dz_creep) * dir_S;
      step -= c.Ad_TS * excess;
    }
  }
  return step;
}

// Integral mode (the default, see the header): the phase (free, approach, contact), the offset z_i and its
// increment, fed forward.
ForceStep IntegralStep(const TickContext& c, const HybridState& state, HybridOutput* o) {
  ForceStep r{Vec6::Zero(), camera::Features::Zero(), state};
  HybridState& next = r.next;
  const double dz_creep = c.p.approach_speed_mps * c.p.tick_s;
  const ForceTarget target{c, OffsetDirection(c)};
  // The offset the image law tracks this tick (before this tick's increment).
  const bool was_contact = state.phase == ForcePhase::kContact;
  double offset_track = state.phase == ForcePhase::kFree ? -c.p.approach_distance_m : state.offset_m;
  double touch = state.touch_offset_m;
  double ray = state.ray_offset_m;
  Vec6 xi_track = c.solve(target.SStarAt(offset_track, ray, was_contact) - c.in.s_px);
  const bool touching = c.f_z > c.threshold;
  if (touching && !was_contact) {
    // Contact: re-anchor the offset at the tool's current position (offset minus the remaining displacement
    // along S z), so that the integrator starts from where the tool is.
    const double remaining = (c.Ad_ST * c.solve(target.SStarAt(offset_track, ray, false) - c.in.s_px, true))(2);
    const double travel_in = TravelBeforeDetection(c, state, offset_track);
    offset_track = std::clamp(offset_track - remaining, -c.p.max_force_offset_m, c.p.max_force_offset_m);
    touch = offset_track;
    ray = touch - travel_in;
    xi_track = c.solve(target.SStarAt(offset_track, ray, true) - c.in.s_px);
    next.phase = ForcePhase::kContact;
    next.contact = true;
    next.touch_offset_m = touch;
    next.ray_offset_m = ray;
    next.touch_force_n = c.f_z;
  } else if (state.phase == ForcePhase::kFree &&
             Rms4(target.SStarAt(offset_track, ray, false) - c.in.s_px) < c.p.approach_start_servo_px) {
    next.phase = ForcePhase::kApproach;
  }
  if (!next.contact) RecordForceRise(c, state, offset_track, &next);
  const bool in_contact = next.phase == ForcePhase::kContact;
  double dz = 0.0;
  if (in_contact) {
    dz = IntegralGain(c, state, was_contact, offset_track, touch, o) * (c.f_d_z - c.f_z);
  } else if (next.phase == ForcePhase::kApproach) {
    dz = dz_creep;
  }
  const double offset_new = std::clamp(offset_track + dz, -c.p.max_force_offset_m, c.p.max_force_offset_m);
  dz = offset_new - offset_track;
  next.offset_m = offset_new;
  const Vec3 dir_S = in_contact ? Vec3(Vec3::UnitZ()) : target.r_S;  // where this tick's increment goes
  r.step = IntegralFeedForward(c, xi_track, dz, dir_S, in_contact, was_contact, next.phase == ForcePhase::kApproach);
  r.s_star = target.SStarAt(offset_new, ray, in_contact);
  return r;
}

// The step limited (in place), the next pose and the tick's figures into `o`.
void WriteStep(const HybridParams& p, const HybridInput& in, const ImageSolver& solve, ForceStep* r, HybridOutput* o) {
  o->step_scale = LimitStep(p.limits, &r->step);
  o->saturated = o->step_scale < 1.0;
  o->step_T = r->step;
  o->X_RT_next = in.X_RT * frames::ExpSE3(r->step);
  o->s_star_px = r->s_star;
  o->servo_error_rms_px = Rms4(r->s_star - in.s_px);
  o->axis_error_rad = solve.axis_error_rad();
  o->phase = r->next.phase;
  o->contact = r->next.contact;
  o->offset_m = r->next.offset_m;
}

}  // namespace

LawStatus HybridLaw::Step(const HybridInput& in, HybridState* state, HybridOutput* out) const {
  HybridOutput o;
  o.phase = state->phase;
  o.contact = state->contact;
  o.offset_m = state->offset_m;
  if (!InputsFinite(in)) {
    o.X_RT_next = in.X_RT.matrix().allFinite() ? in.X_RT : Pose::Identity();
    *out = o;
    return LawStatus::kBadInput;
  }
  o.X_RT_next = in.X_RT;

  const Pose X_TC = in.X_RT.inverse() * in.X_RC;
  const Pose X_CT = X_TC.inverse();
  const Pose X_CS = X_CT * p_.X_TS;
  const Mat6 Ad_TC = frames::Adjoint(X_TC);
  const Mat6 Ad_TS = frames::Adjoint(p_.X_TS);
  const Mat6 Ad_ST = frames::Adjoint(p_.X_TS.inverse());

  camera::Mat86 L;
  if (camera_.Interaction(p_.depth_choice, in.s_px, in.Z_m, in.s_d_px, in.Z_d_m, &L) != camera::InteractionStatus::kOk) {
    *out = o;
    return LawStatus::kBadInput;
  }
  // Feature change of a sensor-frame displacement d_S: -L Ad(X_CS) d_S. Only its column 2 is needed in integral
  // mode, the whole matrix in proportional mode.
  // Without W (seed parity, use_sensor_to_camera_transform = false) the sensor-frame displacement is used
  // directly as the camera twist, as the report's code did: -L d_S.
  const camera::Mat86 LW = p_.use_sensor_to_camera_transform ? camera::Mat86(L * frames::Adjoint(X_CS)) : L;

  ImageSolver solve(p_, Ad_TC);
  const LawStatus prepared = solve.Prepare(in, L, X_CT);
  if (prepared != LawStatus::kOk) {
    *out = o;
    return prepared;
  }

  const double f_z = in.f_S(2);
  const double f_d_z = p_.f_d_S(2);
  const double threshold = std::max(p_.contact_threshold_ratio * f_d_z, p_.contact_threshold_min_n);
  o.force_error_n = f_d_z - f_z;
  o.image_error_rms_px = Rms4(in.s_d_px - in.s_px);

  const TickContext c{p_, in, LW, X_CS, Ad_TS, Ad_ST, solve, f_z, f_d_z, threshold};
  ForceStep r = p_.force_mode == ForceMode::kProportional ? ProportionalStep(c, *state) : IntegralStep(c, *state, &o);

  WriteStep(p_, in, solve, &r, &o);
  if (!o.X_RT_next.matrix().allFinite()) {
    o.X_RT_next = in.X_RT;
    o.step_T.setZero();
    *out = o;
    return LawStatus::kBadInput;
  }
  *state = r.next;
  *out = o;
  return LawStatus::kOk;
}

}  // namespace hfv::control
