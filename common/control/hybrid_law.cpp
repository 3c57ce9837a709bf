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

  // Image-law solver (tip twist, tool axes, that removes the image error e): its Jacobians.
  const bool use_axis = in.use_axis_target;
  Vec3 w_tilt = Vec3::Zero();
  double axis_error = 0.0;
  camera::Mat68 L_pinv;
  Eigen::Matrix<double, 4, 8> Jf_pinv;
  Eigen::Matrix<double, 8, 2> J_tilt;
  if (use_axis) {
    const Vec3 a_T = in.X_RT.linear().transpose() * in.axis_target_R;
    w_tilt = TiltToward(a_T, &axis_error);
    const camera::Mat86 J = L * frames::Adjoint(X_CT);  // delta s = -J xi_T
    Eigen::Matrix<double, 8, 4> J_free;
    J_free << J.col(0), J.col(1), J.col(2), J.col(5);
    J_tilt << J.col(3), J.col(4);
    if (camera::PseudoInverseT<8, 4>(J_free, p_.pinv_damping, &Jf_pinv) != camera::PinvStatus::kOk) {
      *out = o;
      return LawStatus::kIllConditioned;
    }
  } else if (camera::PseudoInverse(L, p_.pinv_damping, &L_pinv) != camera::PinvStatus::kOk) {
    *out = o;
    return LawStatus::kIllConditioned;
  }
  // solve(e) returns the gained step K xi_T (before the force feed-forward and the limits); solve(e, true) the
  // unit-gain twist (K = 1, full tilt), i.e. the whole remaining motion.
  // With the orientation target the tilt step actually applied is K_tilt w_tilt; the free components remove the
  // image error at their own gains and compensate, in least squares, the feature change of that applied tilt:
  //   step_free = K_free (-J_free^+ e) - J_free^+ J_tilt (K_tilt w_tilt),
  // so that the predicted feature change of the step, projected on the range of J_free, is K_free's image-law
  // target whatever K_tilt (equal to the former K (-J_free^+ (e + J_tilt w_tilt)) when K_tilt = K).
  auto solve = [&](const camera::Features& e, bool unit = false) -> Vec6 {
    const Vec6 gain = unit ? Vec6(Vec6::Ones()) : p_.gain_T;
    Vec6 step_T;
    if (use_axis) {
      const Eigen::Vector2d tilt_applied = (unit ? 1.0 : p_.tilt_gain) * w_tilt.head<2>();
      Eigen::Vector4d gain_free;
      gain_free << gain(0), gain(1), gain(2), gain(5);
      const Eigen::Vector4d step_free = gain_free.cwiseProduct(-Jf_pinv * e) - Jf_pinv * (J_tilt * tilt_applied);
      step_T << step_free(0), step_free(1), step_free(2), tilt_applied(0), tilt_applied(1), step_free(3);
    } else {
      step_T = gain.cwiseProduct(Ad_TC * (-L_pinv * e));  // xi_C = -L^+ e at the camera origin; xi_T = Ad(X_TC) xi_C
    }
    return step_T;
  };

  const double f_z = in.f_S(2);
  const double f_d_z = p_.f_d_S(2);
  const double threshold = std::max(p_.contact_threshold_ratio * f_d_z, p_.contact_threshold_min_n);
  o.force_error_n = f_d_z - f_z;
  o.image_error_rms_px = Rms4(in.s_d_px - in.s_px);

  Vec6 step;
  camera::Features s_star;
  HybridState next = *state;
  if (p_.force_mode == ForceMode::kProportional) {
    const Vec6 d_S = p_.compliance_S.cwiseProduct(p_.f_d_S - in.f_S);
    s_star = in.s_d_px - LW * d_S;
    step = solve(s_star - in.s_px);
    next.contact = f_z > threshold;
    next.phase = next.contact ? ForcePhase::kContact : ForcePhase::kFree;
    next.offset_m = d_S(2);
  } else {
    const double dz_creep = p_.approach_speed_mps * p_.tick_s;
    // The direction of z_i before contact: the tool axis turned toward the line of sight, with a unit z component.
    Vec3 r_S = Vec3::UnitZ();
    const double w = std::clamp(in.line_of_sight_weight, 0.0, 1.0);
    if (p_.use_sensor_to_camera_transform && w > 0.0 && in.line_of_sight_C.norm() > 0.0) {
      const Vec3 r = X_CS.linear().transpose() * in.line_of_sight_C.normalized();
      if (r.z() > 0.5) r_S = Vec3::UnitZ() + w * (r / r.z() - Vec3::UnitZ());
    }
    // The force target's displacement for offset z_i: in contact, z_r (where the skin was met) along r_S = u_S
    // and the rest along the tool axis.
    auto displacement = [&](double offset, double ray, bool contact) -> Vec6 {
      const double on_ray = contact ? ray : offset;
      Vec6 d = Vec6::Zero();
      d.head<3>() = on_ray * r_S + (offset - on_ray) * Vec3::UnitZ();
      return d;
    };
    auto s_star_at = [&](double offset, double ray, bool contact) -> camera::Features {
      return in.s_d_px - LW * displacement(offset, ray, contact);
    };
    // The offset the image law tracks this tick (before this tick's increment).
    const bool was_contact = state->phase == ForcePhase::kContact;
    double offset_track = state->phase == ForcePhase::kFree ? -p_.approach_distance_m : state->offset_m;
    double touch = state->touch_offset_m;
    double ray = state->ray_offset_m;
    Vec6 xi_track = solve(s_star_at(offset_track, ray, was_contact) - in.s_px);
    double dz = 0.0;
    const bool touching = f_z > threshold;
    // The offset at which f_S,z crossed `level` since the previous tick (linear between the two ticks).
    auto crossing = [&](double level) {
      if (!state->have_previous || !(state->previous_force_n < level) || !(f_z > state->previous_force_n)) {
        return offset_track;
      }
      const double a = (level - state->previous_force_n) / (f_z - state->previous_force_n);
      return state->previous_offset_m + std::clamp(a, 0.0, 1.0) * (offset_track - state->previous_offset_m);
    };
    if (touching && !was_contact) {
      // Contact: re-anchor the offset at the tool's current position (offset minus the remaining displacement
      // along S z), so that the integrator starts from where the tool is.
      const double remaining = (Ad_ST * solve(s_star_at(offset_track, ray, false) - in.s_px, true))(2);
      // The travel into the skin since it was met: past the threshold's crossing, and f_c / k before it.
      double travel_in = 0.0;
      const double z_2 = crossing(threshold);
      const double z_1 = state->half_threshold_offset_m;
      if (std::isfinite(z_1) && z_2 >= z_1) travel_in = (offset_track - z_2) + 2.0 * (z_2 - z_1);
      travel_in = std::clamp(travel_in, 0.0, kMaxTouchTravelM);
      offset_track = std::clamp(offset_track - remaining, -p_.max_force_offset_m, p_.max_force_offset_m);
      touch = offset_track;
      ray = touch - travel_in;
      xi_track = solve(s_star_at(offset_track, ray, true) - in.s_px);
      next.phase = ForcePhase::kContact;
      next.contact = true;
      next.touch_offset_m = touch;
      next.ray_offset_m = ray;
      next.touch_force_n = f_z;
    } else if (state->phase == ForcePhase::kFree &&
               Rms4(s_star_at(offset_track, ray, false) - in.s_px) < p_.approach_start_servo_px) {
      next.phase = ForcePhase::kApproach;
    }
    if (!next.contact) {  // the force's rise before contact, for the travel into the skin at the touch
      if (f_z < 0.25 * threshold) next.half_threshold_offset_m = std::numeric_limits<double>::quiet_NaN();
      if (f_z >= 0.5 * threshold && state->have_previous && state->previous_force_n < 0.5 * threshold) {
        next.half_threshold_offset_m = crossing(0.5 * threshold);
      }
      next.have_previous = true;
      next.previous_offset_m = offset_track;
      next.previous_force_n = f_z;
    }
    const bool in_contact = next.phase == ForcePhase::kContact;
    if (in_contact) {
      double k_i = p_.integral_gain_m_per_n;
      const double travel = offset_track - touch;  // the force target's travel into the skin since the touch
      if (was_contact && travel >= kStiffnessTravelM) {
        const double k = (f_z - state->touch_force_n) / travel;
        if (k > 0.0) {
          o.stiffness_n_per_m = k;
          if (p_.integral_min_loop_gain > 0.0) {
            k_i = std::clamp(p_.integral_min_loop_gain / k, k_i, kMaxIntegralGainRaise * k_i);
          }
        }
      }
      o.integral_gain_m_per_n = k_i;
      dz = k_i * (f_d_z - f_z);
    } else if (next.phase == ForcePhase::kApproach) {
      dz = dz_creep;
    }
    const double offset_new = std::clamp(offset_track + dz, -p_.max_force_offset_m, p_.max_force_offset_m);
    dz = offset_new - offset_track;
    next.offset_m = offset_new;
    const Vec3 dir_S = in_contact ? Vec3(Vec3::UnitZ()) : r_S;  // where this tick's increment goes
    Vec6 d_ff = Vec6::Zero();
    d_ff.head<3>() = dz * dir_S;
    if (in_contact && was_contact) {
      // In contact the image law's share of the tool axis is slow (contact_axis_track_m a tick at most): it
      // would press the tool in or draw it out as fast as s* moves (the tool turning toward the refined normal,
      // the touch-plane correction), and a stiff skin turns tens of micrometres into force peaks. The force
      // loop's own increment is not limited by it.
      Vec6 xi_S = Ad_ST * xi_track;
      xi_S(2) = std::clamp(xi_S(2), -p_.contact_axis_track_m, p_.contact_axis_track_m);
      xi_track = Ad_TS * xi_S;
    }
    step = xi_track + Ad_TS * d_ff;
    if (next.phase == ForcePhase::kApproach) {
      // Creep: at most approach_speed along the tool axis, into the skin.
      const double along = (Ad_ST * step)(2);
      if (along > dz_creep) {
        Vec6 excess = Vec6::Zero();
        excess.head<3>() = (along - dz_creep) * dir_S;
        step -= Ad_TS * excess;
      }
    }
    s_star = s_star_at(offset_new, ray, in_contact);
  }

  o.step_scale = LimitStep(p_.limits, &step);
  o.saturated = o.step_scale < 1.0;
  o.step_T = step;
  o.X_RT_next = in.X_RT * frames::ExpSE3(step);
  o.s_star_px = s_star;
  o.servo_error_rms_px = Rms4(s_star - in.s_px);
  o.axis_error_rad = axis_error;
  o.phase = next.phase;
  o.contact = next.contact;
  o.offset_m = next.offset_m;
  if (!o.X_RT_next.matrix().allFinite()) {
    o.X_RT_next = in.X_RT;
    o.step_T.setZero();
    *out = o;
    return LawStatus::kBadInput;
  }
  *state = next;
  *out = o;
  return LawStatus::kOk;
}

}  // namespace hfv::control
