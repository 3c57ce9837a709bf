#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>

#include "camera/pinhole.hpp"
#include "control/home_law.hpp"
#include "control/hybrid_law.hpp"
#include "control/step_limits.hpp"
#include "frames/frames.hpp"

namespace hfv::control {
namespace {

using frames::Mat3;
using frames::Pose;
using frames::Vec3;
using frames::Vec6;

constexpr double kDeg = M_PI / 180.0;

Pose LookAt(const Vec3& eye_W, const Vec3& target_W, const Vec3& up_hint_W) {
  const Vec3 z = (target_W - eye_W).normalized();
  const Vec3 x = up_hint_W.cross(z).normalized();
  const Vec3 y = z.cross(x);
  Pose X = Pose::Identity();
  X.linear().col(0) = x;
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  X.translation() = eye_W;
  return X;
}

// The pure-math scene: world W with the skin top at z = 0 (normal +z), an RCM frame R, an oblique camera about
// 0.1 m from the spot, and four landmarks on a plate `height` above the tip (irregular quadrilateral, ~12 mm).
struct Scene {
  Pose X_WR = frames::FromPositionRpy(Vec3(0.01, -0.02, 0.12), Vec3(M_PI, 0.1, 0.3));
  Vec3 spot_W = Vec3(0.002, -0.001, 0.0);
  Pose X_WC;
  Pose X_WT_spot;  // tip on the spot, tool z into the skin
  double height_m = 6e-3;
  Vec3 plate_xy[4] = {Vec3(0.0065, 0.0010, 0), Vec3(-0.0020, 0.0058, 0), Vec3(-0.0055, -0.0025, 0),
                      Vec3(0.0015, -0.0060, 0)};
  Scene() {
    // 35 deg off the normal, 20 deg about it, 0.1 m from the spot.
    const Vec3 dir = Vec3(std::sin(35 * kDeg) * std::cos(20 * kDeg), std::sin(35 * kDeg) * std::sin(20 * kDeg),
                          std::cos(35 * kDeg));
    X_WC = LookAt(spot_W + 0.1 * dir, spot_W, Vec3(0.3, 1.0, 0.1));
    X_WT_spot = Pose::Identity();
    X_WT_spot.linear() = Eigen::AngleAxisd(0.4, Vec3::UnitZ()).toRotationMatrix() *
                         Eigen::AngleAxisd(M_PI, Vec3::UnitX()).toRotationMatrix();
    X_WT_spot.translation() = spot_W;
  }
  Vec3 Landmark_T(int i, double height) const { return Vec3(plate_xy[i].x(), plate_xy[i].y(), -height); }
  void Features(const camera::PinholeCamera& cam, const Pose& X_WT, double height, camera::Features* s,
                camera::Depths* Z) const {
    const Pose X_CT = X_WC.inverse() * X_WT;
    Vec3 p[4];
    for (int i = 0; i < 4; ++i) p[i] = X_CT * Landmark_T(i, height);
    EXPECT_EQ(cam.ProjectFeatures(p, s, Z), camera::ProjectStatus::kOk);
  }
};

// Second-order low-pass (Butterworth, zeta = 0.707), semi-implicit Euler at 1 kHz.
struct LowPass2 {
  double w = 2 * M_PI * 15.0;
  double zeta = 0.707;
  double x = 0.0;
  double xd = 0.0;
  double Step(double u, double dt) {
    xd += dt * (w * w * (u - x) - 2 * zeta * w * xd);
    x += dt * xd;
    return x;
  }
};

struct RunResult {
  double final_servo_px = 0;
  double final_image_px = 0;
  double final_force_n = 0;   // true force, mean over the last tick
  double tail_mean_force_n = 0;  // true force, mean over the last 100 ticks
  double peak_force_n = 0;    // true 1 kHz force over the run
  double final_place_mm = 0;  // tip to spot in the skin plane
  double final_axis_deg = 0;  // tool z vs inward normal
  int contact_losses = 0;     // after first contact: force below 0.1 f_d for > 5 ms
  int late_sign_changes = 0;  // sign changes of (f - f_ref) beyond 0.05 f_d in the last 300 ticks
  double late_amplitude_n = 0;
  int first_contact_tick = -1;
  int bad_status = 0;
  // From the first contact until the tick mean of the true force stays within 10 % of f_d to the end [s]
  // (-1: never settled).
  double settle_s = -1;
  double last_stiffness_n_per_m = 0;  // HybridOutput::stiffness_n_per_m of the last tick
};

struct RunConfig {
  double k_n_per_m = 500.0;
  double damping_ns_per_m = 2.0;
  double height_error_m = 0.0;  // desired features computed with height + error
  bool axis_target = true;
  int ticks = 900;
  // true: the tip moves linearly across the tick (as the sim interpolates its joint setpoint); false: the pose is
  // set at the start of the tick and held (the idealised model of docs/METHOD.md §Gain's loop-gain analysis; the
  // velocity impulse of the jump is left out of the damping term).
  bool interpolate = true;
  double noise_n = 0.0;  // sensor noise sigma on the raw 1 kHz force before the filter [N]
  double f_ref_n = 0.5;  // reference for the oscillation count
  // s_d computed with the spot moved this far along the camera's line of sight (a camera depth error) [m]
  double depth_error_m = 0.0;
  double line_of_sight_weight = 0.0;  // HybridInput::line_of_sight_weight (the line: camera to that spot)
  const char* name = "";
};

RunResult RunClosedLoop(const HybridLaw& law, const RunConfig& rc) {
  const Scene sc;
  const camera::PinholeCamera& cam = law.camera();
  const double tick_s = 0.033;
  const int substeps = 33;
  const double dt = tick_s / substeps;
  const double f_d = 0.5;
  camera::Features s_d;
  camera::Depths Z_d;
  Pose X_WT_seen = sc.X_WT_spot;  // the spot as the camera estimates it
  const Vec3 sight_W = (sc.spot_W - sc.X_WC.translation()).normalized();
  X_WT_seen.translation() += rc.depth_error_m * sight_W;
  sc.Features(cam, X_WT_seen, sc.height_m + rc.height_error_m, &s_d, &Z_d);
  // Start a few mm and a few degrees off the spot, 4 mm above it.
  Vec6 off;
  off << 3e-3, -2e-3, -4e-3, 3 * kDeg, -4 * kDeg, 5 * kDeg;
  Pose X_WT = sc.X_WT_spot * frames::ExpSE3(off);
  HybridState state;
  state.Reset();
  LowPass2 filter;
  RunResult r;
  double f_true = 0.0;
  double last_tick_mean = 0.0;
  int below_ms = 0;
  bool losing = false;
  double prev_sign = 0.0;
  HybridOutput out;
  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 1.0);
  double tail_sum = 0.0;
  int tail_n = 0;
  int last_unsettled_tick = -1;
  for (int n = 0; n < rc.ticks; ++n) {
    HybridInput in;
    sc.Features(cam, X_WT, sc.height_m, &in.s_px, &in.Z_m);
    in.s_d_px = s_d;
    in.Z_d_m = Z_d;
    // Filtered wrench of the tool on the skin (pushing into the skin, -z_W), in S = T axes.
    in.f_S.setZero();
    in.f_S.head<3>() = X_WT.linear().transpose() * Vec3(0, 0, -filter.x);
    in.X_RT = sc.X_WR.inverse() * X_WT;
    in.X_RC = sc.X_WR.inverse() * sc.X_WC;
    in.use_axis_target = rc.axis_target;
    in.axis_target_R = sc.X_WR.linear().transpose() * Vec3(0, 0, -1);
    in.line_of_sight_C = sc.X_WC.inverse() * X_WT_seen.translation();
    in.line_of_sight_weight = rc.line_of_sight_weight;
    if (law.Step(in, &state, &out) != LawStatus::kOk) ++r.bad_status;
    const Pose X_WT_next = sc.X_WR * out.X_RT_next;
    // 1 kHz contact: the tip moves linearly across the tick (the sim interpolates its setpoint).
    const double z0 = -X_WT.translation().z();
    const double z1 = -X_WT_next.translation().z();
    double sum = 0.0;
    for (int j = 1; j <= substeps; ++j) {
      const double pen = rc.interpolate ? z0 + (z1 - z0) * j / substeps : z1;
      const double vel = rc.interpolate ? (z1 - z0) / tick_s : 0.0;
      f_true = pen > 0.0 ? std::max(0.0, rc.k_n_per_m * pen + rc.damping_ns_per_m * vel) : 0.0;
      filter.Step(f_true + rc.noise_n * noise(rng), dt);
      sum += f_true;
      r.peak_force_n = std::max(r.peak_force_n, f_true);
      if (r.first_contact_tick < 0 && f_true > 0.1 * f_d) r.first_contact_tick = n;
      if (r.first_contact_tick >= 0) {
        if (f_true < 0.1 * f_d) {
          if (++below_ms > 5 && !losing) {
            losing = true;
            ++r.contact_losses;
          }
        } else {
          below_ms = 0;
          losing = false;
        }
      }
    }
    last_tick_mean = sum / substeps;
    if (r.first_contact_tick >= 0 && std::abs(last_tick_mean - f_d) > 0.1 * f_d) last_unsettled_tick = n;
    if (n >= rc.ticks - 100) {
      tail_sum += last_tick_mean;
      ++tail_n;
    }
    if (n >= rc.ticks - 300) {
      const double dev = last_tick_mean - rc.f_ref_n;
      r.late_amplitude_n = std::max(r.late_amplitude_n, std::abs(dev));
      if (std::abs(dev) > 0.05 * f_d) {
        const double sign = dev > 0 ? 1.0 : -1.0;
        if (prev_sign != 0.0 && sign != prev_sign) ++r.late_sign_changes;
        prev_sign = sign;
      }
    }
    X_WT = X_WT_next;
  }
  if (r.first_contact_tick >= 0 && last_unsettled_tick < rc.ticks - 1) {
    r.settle_s = (last_unsettled_tick + 1 - r.first_contact_tick) * tick_s;
  }
  r.last_stiffness_n_per_m = out.stiffness_n_per_m;
  r.final_servo_px = out.servo_error_rms_px;
  r.final_image_px = out.image_error_rms_px;
  r.final_force_n = last_tick_mean;
  r.tail_mean_force_n = tail_sum / tail_n;
  r.final_place_mm = 1e3 * (X_WT.translation() - sc.spot_W).head<2>().norm();
  r.final_axis_deg = std::acos(std::clamp(X_WT.linear().col(2).dot(Vec3(0, 0, -1)), -1.0, 1.0)) / kDeg;
  std::printf("[closed loop] %-34s %s k=%6.0f N/m dh=%+.1f mm: servo %.4f px, image %.3f px, force %.4f N (%.2f%% of "
              "f_d), peak %.4f N (%.3f f_d), place %.3f mm, axis %.3f deg, first contact tick %d, losses %d, late "
              "sign changes %d (amp %.3f N)\n",
              rc.name, rc.interpolate ? "interp" : "jump  ", rc.k_n_per_m, rc.height_error_m * 1e3, r.final_servo_px, r.final_image_px, r.final_force_n,
              100.0 * (r.final_force_n - f_d) / f_d, r.peak_force_n, r.peak_force_n / f_d, r.final_place_mm,
              r.final_axis_deg, r.first_contact_tick, r.contact_losses, r.late_sign_changes, r.late_amplitude_n);
  return r;
}

HybridParams VisionOnlyParams() {
  HybridParams p = DefaultHybridParams();
  p.force_mode = ForceMode::kProportional;
  p.compliance_S.setZero();
  return p;
}

TEST(HybridLaw, DefaultsAreValidAndBadParamsNameTheField) {
  EXPECT_NO_THROW(HybridLaw(DefaultHybridParams(), camera::DefaultIntrinsics()));
  // The offset bound: below the 6 mm marker height minus the 0.8 mm sphere radius (the plate stays above the skin
  // if contact is never seen), above the 2 mm height error + 0.5 N / 200 N/m the bar needs.
  EXPECT_LT(DefaultHybridParams().max_force_offset_m, 6e-3 - 0.8e-3);
  EXPECT_GT(DefaultHybridParams().max_force_offset_m, 2e-3 + 0.5 / 200.0);
  HybridParams p = DefaultHybridParams();
  p.integral_gain_m_per_n = -1.0;
  try {
    HybridLaw law(p, camera::DefaultIntrinsics());
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("integral_gain_m_per_n"), std::string::npos) << e.what();
  }
  p = DefaultHybridParams();
  p.f_d_S(2) = 0.0;
  EXPECT_THROW(HybridLaw(p, camera::DefaultIntrinsics()), std::invalid_argument);
  p.force_mode = ForceMode::kProportional;  // f_d = 0 is allowed in the report's form (parity profile)
  EXPECT_NO_THROW(HybridLaw(p, camera::DefaultIntrinsics()));
  p = DefaultHybridParams();
  p.limits.max_rotation_rad = 0.0;
  EXPECT_THROW(HybridLaw(p, camera::DefaultIntrinsics()), std::invalid_argument);
  HomeParams h = DefaultHomeParams();
  h.gain_T(4) = 3.0;
  EXPECT_THROW(HomeLaw{h}, std::invalid_argument);
}

TEST(HybridLaw, BadInputHolds) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  const Scene sc;
  HybridInput in;
  sc.Features(law.camera(), sc.X_WT_spot, sc.height_m, &in.s_px, &in.Z_m);
  in.s_d_px = in.s_px;
  in.Z_d_m = in.Z_m;
  in.X_RT = sc.X_WR.inverse() * sc.X_WT_spot;
  in.X_RC = sc.X_WR.inverse() * sc.X_WC;
  in.s_px(3) = NAN;
  HybridState st;
  st.offset_m = 1.234;
  HybridOutput out;
  EXPECT_EQ(law.Step(in, &st, &out), LawStatus::kBadInput);
  EXPECT_EQ(st.offset_m, 1.234);
  EXPECT_EQ(out.step_T.norm(), 0.0);
  EXPECT_TRUE(out.X_RT_next.isApprox(in.X_RT));
  in.s_px(3) = 1.0;
  in.Z_m(1) = 0.0;
  EXPECT_EQ(law.Step(in, &st, &out), LawStatus::kBadInput);
}

// (a) A pure rotation command about the tip leaves the tip's position unchanged: the desired image is the tool
// rotated about its tip, the law's step is (to first order) a pure rotation at the tip, and exp of a pure rotation
// keeps the tip in place. Without the transform (applying xi_C at the tip) the tip would move by w x p_CT.
TEST(HybridLaw, PureRotationAboutTipKeepsTipPosition) {
  HybridParams p = VisionOnlyParams();
  p.gain_T = Vec6::Ones();
  const HybridLaw law(p, camera::DefaultIntrinsics());
  const Scene sc;
  const Vec3 w(0.8e-4, -1.1e-4, 0.6e-4);
  Vec6 rot = Vec6::Zero();
  rot.tail<3>() = w;
  const Pose X_WT = sc.X_WT_spot;
  HybridInput in;
  sc.Features(law.camera(), X_WT, sc.height_m, &in.s_px, &in.Z_m);
  sc.Features(law.camera(), X_WT * frames::ExpSE3(rot), sc.height_m, &in.s_d_px, &in.Z_d_m);
  in.X_RT = sc.X_WR.inverse() * X_WT;
  in.X_RC = sc.X_WR.inverse() * sc.X_WC;
  HybridState st;
  HybridOutput out;
  ASSERT_EQ(law.Step(in, &st, &out), LawStatus::kOk);
  const Vec6 xi_C = frames::Adjoint((sc.X_WC.inverse() * X_WT)) * out.step_T;
  std::printf("[rotation about tip] |w| commanded %.3e rad, step |w| %.3e rad, step |v| %.3e m, tip moved %.3e m; "
              "the same motion at the camera origin has |v| %.3e m\n",
              w.norm(), out.step_T.tail<3>().norm(), out.step_T.head<3>().norm(),
              (out.X_RT_next.translation() - in.X_RT.translation()).norm(), xi_C.head<3>().norm());
  EXPECT_LT((out.step_T.tail<3>() - w).norm(), 1e-3 * w.norm());
  EXPECT_LT(out.step_T.head<3>().norm(), 1e-3 * w.norm() * 0.1);
  EXPECT_LT((out.X_RT_next.translation() - in.X_RT.translation()).norm(), 1e-8);
  EXPECT_GT(xi_C.head<3>().norm(), 0.5 * w.norm() * 0.05);  // the camera-origin twist does translate
  // And exactly: a pure-rotation step keeps the tip where it is.
  const Pose moved = in.X_RT * frames::ExpSE3(rot);
  EXPECT_LT((moved.translation() - in.X_RT.translation()).norm(), 1e-15);
}

// Orientation target with K_tilt != K_T: the free components (v_x, v_y, v_z, w_z) are solved against the tilt
// step actually applied, so the step's feature change, projected on the range of J_free, is exactly the image
// law's target K e for the free part. (Solving them against the full tilt, as before, leaves an error
// (K - K_tilt) P J_tilt w_tilt there.) J is taken by finite differences of the projection, independently of L.
TEST(HybridLaw, OrientationTargetFreePartMatchesImageLawForAnyTiltGain) {
  HybridParams p = VisionOnlyParams();
  p.depth_choice = camera::DepthChoice::kCurrent;  // L at the current pose: the finite-difference J matches it
  const double k = 0.3;
  p.gain_T = Vec6::Constant(k);
  p.tilt_gain = 0.1;
  const HybridLaw law(p, camera::DefaultIntrinsics());
  const Scene sc;
  Vec6 off;
  off << 3e-4, -2e-4, -5e-4, 2 * kDeg, -1.5 * kDeg, 1 * kDeg;
  const Pose X_WT = sc.X_WT_spot * frames::ExpSE3(off);
  HybridInput in;
  sc.Features(law.camera(), X_WT, sc.height_m, &in.s_px, &in.Z_m);
  sc.Features(law.camera(), sc.X_WT_spot, sc.height_m, &in.s_d_px, &in.Z_d_m);
  in.X_RT = sc.X_WR.inverse() * X_WT;
  in.X_RC = sc.X_WR.inverse() * sc.X_WC;
  in.use_axis_target = true;
  in.axis_target_R = sc.X_WR.linear().transpose() * Vec3(0, 0, -1);
  HybridState st;
  HybridOutput out;
  ASSERT_EQ(law.Step(in, &st, &out), LawStatus::kOk);
  ASSERT_FALSE(out.saturated);
  // delta s = -J xi_T (tip twist, tool axes), by central differences.
  Eigen::Matrix<double, 8, 6> J;
  const double eps = 1e-7;
  for (int i = 0; i < 6; ++i) {
    Vec6 d = Vec6::Zero();
    d(i) = eps;
    camera::Features sp, sm;
    camera::Depths Zp, Zm;
    sc.Features(law.camera(), X_WT * frames::ExpSE3(d), sc.height_m, &sp, &Zp);
    sc.Features(law.camera(), X_WT * frames::ExpSE3(-d), sc.height_m, &sm, &Zm);
    J.col(i) = -(sp - sm) / (2 * eps);
  }
  Eigen::Matrix<double, 8, 4> Jf;
  Jf << J.col(0), J.col(1), J.col(2), J.col(5);
  Eigen::Matrix<double, 8, 2> Jt;
  Jt << J.col(3), J.col(4);
  const Eigen::Matrix<double, 8, 8> P = Jf * (Jf.transpose() * Jf).inverse() * Jf.transpose();
  const camera::Features e = in.s_d_px - in.s_px;
  const camera::Features target = k * P * e;
  const camera::Features predicted = -J * out.step_T;
  const double residual = (P * predicted - target).norm();
  // What the former solve (free part against the full tilt, then K) would leave: (K - K_tilt) P J_tilt w_tilt.
  const Eigen::Vector2d w_tilt = out.step_T.segment<2>(3) / p.tilt_gain;
  const double former = ((k - p.tilt_gain) * P * Jt * w_tilt).norm();
  std::printf("[orientation target] K_T %.2f, K_tilt %.2f, tilt %.3f deg (step %.4f deg): |P ds - K P e| = %.2e px "
              "(|K P e| = %.3f px); the former solve would leave %.3f px\n",
              k, p.tilt_gain, out.axis_error_rad / kDeg, out.step_T.segment<2>(3).norm() / kDeg, residual,
              target.norm(), former);
  EXPECT_NEAR(out.step_T.segment<2>(3).norm(), p.tilt_gain * out.axis_error_rad, 1e-3 * out.axis_error_rad);
  EXPECT_GT(former, 0.05);  // the case has teeth: the former form is off by this much
  EXPECT_LT(residual, 1e-3 * target.norm() + 1e-4);
}

// The sensor-to-camera transform W = Ad(X_CS) on the force displacement, and the parity profile's "no W".
TEST(HybridLaw, SensorToCameraTransformSwitch) {
  HybridParams p = DefaultHybridParams();
  p.force_mode = ForceMode::kProportional;
  p.depth_choice = camera::DepthChoice::kDesired;  // L at s_d: s* is then the first-order displaced image
  p.compliance_S << 2e-4, 0.0, 3e-4, 0.0, 0.0, 0.0;
  HybridParams p_off = p;
  p_off.use_sensor_to_camera_transform = false;
  EXPECT_TRUE(p.use_sensor_to_camera_transform);  // the default applies W
  const HybridLaw on(p, camera::DefaultIntrinsics());
  const HybridLaw off(p_off, camera::DefaultIntrinsics());
  const Scene sc;
  HybridInput in;
  sc.Features(on.camera(), sc.X_WT_spot, sc.height_m, &in.s_px, &in.Z_m);
  in.s_d_px = in.s_px;
  in.Z_d_m = in.Z_m;
  in.X_RT = sc.X_WR.inverse() * sc.X_WT_spot;
  in.X_RC = sc.X_WR.inverse() * sc.X_WC;
  in.f_S.setZero();  // no contact: d_S = C_S f_d
  const Vec6 d_S = p.compliance_S.cwiseProduct(p.f_d_S);
  HybridState st_on, st_off;
  HybridOutput o_on, o_off;
  ASSERT_EQ(on.Step(in, &st_on, &o_on), LawStatus::kOk);
  ASSERT_EQ(off.Step(in, &st_off, &o_off), LawStatus::kOk);
  // W on: s* is the image of the landmarks with the tool displaced by d_S in S (= T), to first order.
  camera::Features s_disp;
  camera::Depths Z_disp;
  sc.Features(on.camera(), sc.X_WT_spot * frames::ExpSE3(d_S), sc.height_m, &s_disp, &Z_disp);
  // W off: s* = s_d - L d_S, the sensor-frame displacement used directly as the camera twist.
  camera::Mat86 L;
  ASSERT_EQ(on.camera().Interaction(camera::DepthChoice::kDesired, in.s_px, in.Z_m, in.s_d_px, in.Z_d_m, &L),
            camera::InteractionStatus::kOk);
  const camera::Features s_star_seed = in.s_d_px - L * d_S;
  const double shift = (s_disp - in.s_d_px).norm();
  std::printf("[W switch] |d_S| %.3e m: displaced image moves %.4f px; W on: |s* - displaced| %.2e px; W off: "
              "|s* - displaced| %.4f px, |s*_off - (s_d - L d_S)| %.2e px\n",
              d_S.norm(), shift, (o_on.s_star_px - s_disp).norm(), (o_off.s_star_px - s_disp).norm(),
              (o_off.s_star_px - s_star_seed).norm());
  EXPECT_LT((o_on.s_star_px - s_disp).norm(), 0.02 * shift);
  EXPECT_LT((o_off.s_star_px - s_star_seed).norm(), 1e-9 * shift);
  EXPECT_GT((o_off.s_star_px - o_on.s_star_px).norm(), 0.2 * shift);
  EXPECT_GT((o_off.step_T - o_on.step_T).norm(), 0.0);
  // W on is the law as before: the same as with the flag left at its default.
  HybridParams p_default = DefaultHybridParams();
  p_default.force_mode = p.force_mode;
  p_default.depth_choice = p.depth_choice;
  p_default.compliance_S = p.compliance_S;
  const HybridLaw dflt(p_default, camera::DefaultIntrinsics());
  HybridState st_d;
  HybridOutput o_d;
  ASSERT_EQ(dflt.Step(in, &st_d, &o_d), LawStatus::kOk);
  EXPECT_EQ(o_d.s_star_px, o_on.s_star_px);
  EXPECT_EQ(o_d.step_T, o_on.step_T);
}

// (b) The pure-math closed loop with the default gains (integral force mode, orientation target).
TEST(HybridLaw, ClosedLoopDefaultGainsConvergeOverStiffnessRange) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  for (bool interpolate : {true, false}) {
    for (double k : {200.0, 500.0, 2000.0}) {
      RunConfig rc;
      rc.k_n_per_m = k;
      rc.ticks = 600;
      rc.interpolate = interpolate;
      rc.name = "hybrid default";
      const RunResult r = RunClosedLoop(law, rc);
      EXPECT_EQ(r.bad_status, 0);
      EXPECT_LT(r.final_servo_px, 0.1) << k;
      EXPECT_NEAR(r.final_force_n, 0.5, 0.02 * 0.5) << k;
      EXPECT_LE(r.peak_force_n, 1.2 * 0.5) << k;
      EXPECT_EQ(r.contact_losses, 0) << k;
      EXPECT_LT(r.final_place_mm, 0.5) << k;
      EXPECT_LT(r.final_axis_deg, 5.0) << k;
    }
  }
}

// A soft skin settles faster with the gain that follows the measured stiffness; a stiff one is left alone (its
// loop gain is above the floor already).
TEST(HybridLaw, SoftSkinSettlesFasterWithTheMeasuredStiffness) {
  HybridParams fixed = DefaultHybridParams();
  fixed.integral_min_loop_gain = 0.0;
  const HybridLaw fixed_law(fixed, camera::DefaultIntrinsics());
  const HybridLaw adaptive_law(DefaultHybridParams(), camera::DefaultIntrinsics());
  ASSERT_GT(adaptive_law.params().integral_min_loop_gain, 0.0);
  for (double k : {200.0, 300.0, 2000.0}) {
    RunConfig rc;
    rc.k_n_per_m = k;
    rc.ticks = 600;
    rc.name = "hybrid, fixed k_i";
    const RunResult f = RunClosedLoop(fixed_law, rc);
    rc.name = "hybrid, k_i from the stiffness";
    const RunResult a = RunClosedLoop(adaptive_law, rc);
    std::printf("[soft skin] k = %4.0f N/m: settle %.3f s with k_i fixed, %.3f s from the stiffness (measured %.0f "
                "N/m); peak %.3f / %.3f N\n",
                k, f.settle_s, a.settle_s, a.last_stiffness_n_per_m, f.peak_force_n, a.peak_force_n);
    ASSERT_GE(f.settle_s, 0.0) << k;
    ASSERT_GE(a.settle_s, 0.0) << k;
    EXPECT_LE(a.peak_force_n, 1.2 * 0.5) << k;
    EXPECT_EQ(a.contact_losses, 0) << k;
    EXPECT_NEAR(a.final_force_n, 0.5, 0.02 * 0.5) << k;
    if (k < 400.0) {  // below 0.08 / 2e-4 = 400 N/m the gain is raised
      EXPECT_LT(a.settle_s, 0.85 * f.settle_s) << k;
      EXPECT_LT(a.settle_s, 1.2) << k;
      EXPECT_NEAR(a.last_stiffness_n_per_m, k, 0.3 * k) << k;
    } else {
      EXPECT_DOUBLE_EQ(a.settle_s, f.settle_s) << k;
      EXPECT_DOUBLE_EQ(a.peak_force_n, f.peak_force_n) << k;
    }
  }
}

TEST(HybridLaw, ClosedLoopWithoutAxisTargetConverges) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  RunConfig rc;
  rc.axis_target = false;
  rc.name = "hybrid default, no axis target";
  const RunResult r = RunClosedLoop(law, rc);
  EXPECT_LT(r.final_servo_px, 0.1);
  EXPECT_NEAR(r.final_force_n, 0.5, 0.01);
  EXPECT_LE(r.peak_force_n, 0.6);
}

// (b) With a +-2 mm marker height error the hybrid law still reaches f_d; vision only (C = 0) misses it.
TEST(HybridLaw, HeightErrorHybridHoldsVisionOnlyMisses) {
  const HybridLaw hybrid(DefaultHybridParams(), camera::DefaultIntrinsics());
  const HybridLaw vision(VisionOnlyParams(), camera::DefaultIntrinsics());
  for (double k : {200.0, 500.0, 2000.0}) {
    for (double dh : {+2e-3, -2e-3}) {
      RunConfig rc;
      rc.k_n_per_m = k;
      rc.height_error_m = dh;
      rc.ticks = 900;
      rc.name = "hybrid default";
      const RunResult h = RunClosedLoop(hybrid, rc);
      EXPECT_LT(h.final_servo_px, 0.1) << k << " " << dh;
      EXPECT_NEAR(h.final_force_n, 0.5, 0.01) << k << " " << dh;
      EXPECT_LE(h.peak_force_n, 0.6) << k << " " << dh;
      EXPECT_EQ(h.contact_losses, 0) << k << " " << dh;
      rc.name = "vision only (C = 0)";
      rc.ticks = 300;
      const RunResult v = RunClosedLoop(vision, rc);
      EXPECT_LT(v.final_servo_px, 0.1);
      if (dh > 0) {
        EXPECT_LT(v.final_force_n, 0.1 * 0.5) << "target too high: no contact, k " << k;
      } else {
        EXPECT_NEAR(v.final_force_n, k * 2e-3, 0.05 * k * 2e-3) << "target too low: k x 2 mm, k " << k;
      }
    }
  }
}

// The proportional (seed-form) law with compliance C_z [m/N] and the tool-axis gain that gives the loop gain
// g = K_z (1 + C_z k) at stiffness k [N/m].
HybridParams ProportionalParams(double C_z, double g, double k) {
  HybridParams p = DefaultHybridParams();
  p.force_mode = ForceMode::kProportional;
  p.compliance_S(2) = C_z;
  p.gain_T(2) = g / (1.0 + C_z * k);
  return p;
}

// A 600-tick run in the model of the analysis (the pose is set each tick, the force follows it), with the
// proportional law's steady force C_z k f_d / (1 + C_z k) as the reference.
RunConfig ProportionalRun(double k, double C_z) {
  RunConfig rc;
  rc.k_n_per_m = k;
  rc.ticks = 600;
  rc.interpolate = false;
  rc.f_ref_n = C_z * k * 0.5 / (1.0 + C_z * k);
  return rc;
}

// The camera's depth error along its line of sight places the tool d sin(view angle) off the spot when the force
// target moves along the tool axis, and not when it moves along the line of sight until contact; a marker height
// error does the opposite (dh tan(view angle)). The scene's camera looks 35 deg off the normal.
TEST(HybridLaw, LineOfSightTradesTheCameraDepthErrorForTheMarkerHeightError) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  auto run = [&](double depth_m, double height_m, double w, const char* name) {
    RunConfig rc;
    rc.depth_error_m = depth_m;
    rc.height_error_m = height_m;
    rc.line_of_sight_weight = w;
    rc.name = name;
    const RunResult r = RunClosedLoop(law, rc);
    EXPECT_EQ(r.bad_status, 0) << name;
    EXPECT_NEAR(r.tail_mean_force_n, 0.5, 0.025) << name;  // the force loop is the same either way
    EXPECT_LE(r.peak_force_n, 0.6) << name;
    return r.final_place_mm;
  };
  const double s35 = std::sin(35 * kDeg), t35 = std::tan(35 * kDeg);
  // 1.5 mm too deep along the line of sight.
  EXPECT_NEAR(run(1.5e-3, 0.0, 0.0, "depth error, tool axis"), 1.5 * s35, 0.15);
  EXPECT_LT(run(1.5e-3, 0.0, 1.0, "depth error, line of sight"), 0.25);  // second-order terms: the plate is 6 mm up
  EXPECT_NEAR(run(1.5e-3, 0.0, 0.5, "depth error, half and half"), 0.5 * 1.5 * s35, 0.15);
  // The plate told 1 mm higher than it is.
  EXPECT_LT(run(0.0, 1e-3, 0.0, "height error, tool axis"), 0.1);
  const double along_sight = run(0.0, 1e-3, 1.0, "height error, line of sight");
  EXPECT_GT(along_sight, 0.7 * t35);
  EXPECT_LT(along_sight, 1.3 * t35);
}

// Along the line of sight, the tool creeps into the skin by f_c / k before the filtered force passes the contact
// threshold f_c; the law takes that travel off the line of sight at the touch, so that on a soft skin, seen 35 deg
// off the normal, the tip still lands on the spot (without it, 0.1 N / 200 N/m tan 35 deg = 0.35 mm beside it).
TEST(HybridLaw, TheTouchEndsTheLineOfSightWhereTheSkinWasMet) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  for (double k : {200.0, 500.0, 2000.0}) {
    RunConfig rc;
    rc.k_n_per_m = k;
    rc.line_of_sight_weight = 1.0;
    rc.name = "line of sight, exact depth";
    const RunResult r = RunClosedLoop(law, rc);
    EXPECT_EQ(r.bad_status, 0) << k;
    EXPECT_NEAR(r.tail_mean_force_n, 0.5, 0.025) << k;
    EXPECT_LT(r.final_place_mm, 0.08) << k << " N/m";
  }
}

TEST(HybridLaw, LineOfSightWeightFromTheQuartetResidual) {
  HybridParams p = DefaultHybridParams();
  EXPECT_EQ(LineOfSightWeight(p, 1.0), 0.0);  // off by default
  p.use_line_of_sight = true;
  p.line_of_sight_from_px = 0.1;
  p.line_of_sight_full_px = 0.2;
  EXPECT_NO_THROW(ValidateHybridParams(p));
  EXPECT_EQ(LineOfSightWeight(p, 0.05), 0.0);
  EXPECT_NEAR(LineOfSightWeight(p, 0.15), 0.5, 1e-12);
  EXPECT_EQ(LineOfSightWeight(p, 0.5), 1.0);
  EXPECT_EQ(LineOfSightWeight(p, NAN), 0.0);
  HybridParams vision_only = p;  // the law takes no line of sight outside the integral mode, nor without W
  vision_only.force_mode = ForceMode::kProportional;
  EXPECT_EQ(LineOfSightWeight(vision_only, 0.5), 0.0);
  HybridParams no_w = p;
  no_w.use_sensor_to_camera_transform = false;
  EXPECT_EQ(LineOfSightWeight(no_w, 0.5), 0.0);
  p.line_of_sight_full_px = 0.1;
  try {
    ValidateHybridParams(p);
    ADD_FAILURE() << "a ramp that does not rise was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("line_of_sight_full_px"), std::string::npos) << e.what();
  }
}

// (c) The proportional (seed-form) law on both sides of the loop-gain bound g = K_z (1 + C_z k).
TEST(HybridLaw, ProportionalLoopGainBound) {
  const double k = 500.0;
  const double C_z = 0.01;  // C_z k = 5
  for (double g : {0.5, 2.5}) {
    const HybridLaw law(ProportionalParams(C_z, g, k), camera::DefaultIntrinsics());
    RunConfig rc = ProportionalRun(k, C_z);
    const std::string name = "proportional g=" + std::to_string(g).substr(0, 3);
    rc.name = name.c_str();
    const RunResult r = RunClosedLoop(law, rc);
    if (g < 1.0) {
      EXPECT_LE(r.peak_force_n, 1.2 * 0.5);
      EXPECT_EQ(r.contact_losses, 0);
      EXPECT_NEAR(r.final_force_n, rc.f_ref_n, 0.01);
      EXPECT_EQ(r.late_sign_changes, 0);
    } else {
      EXPECT_TRUE(r.contact_losses >= 2 || r.late_sign_changes >= 10)
          << "losses " << r.contact_losses << " sign changes " << r.late_sign_changes;
      EXPECT_GT(r.late_amplitude_n, 0.1 * 0.5);
      EXPECT_GT(r.peak_force_n, 1.2 * 0.5);
    }
    // For information: with the tip interpolated across the tick the filtered force lags about half a tick,
    // which moves the bound (a reader of the numbers sees how much).
    rc.interpolate = true;
    RunClosedLoop(law, rc);
  }
}

// The proportional law at g = K_z (1 + C_z k) = 1.5, k = 2000 N/m: 1 < g < 2, so the analysis predicts a stable
// but oscillatory loop (the error is multiplied by 1 - g = -0.5 per tick): the peak exceeds 1.2 x the steady
// force C_z k f_d / (1 + C_z k), and it still converges onto it.
TEST(HybridLaw, ProportionalLoopGainOscillatoryButStable) {
  const double k = 2000.0;
  const double C_z = 0.01;  // C_z k = 20
  const double g = 1.5;
  const HybridLaw law(ProportionalParams(C_z, g, k), camera::DefaultIntrinsics());
  RunConfig rc = ProportionalRun(k, C_z);
  rc.name = "proportional g=1.5 k=2000";
  const RunResult r = RunClosedLoop(law, rc);
  std::printf("[loop gain] g=%.2f k=%.0f: steady force (analysis) %.4f N, final %.4f N, peak %.4f N = %.3f x "
              "steady, late sign changes %d, late amplitude %.4f N, contact losses %d\n",
              g, k, rc.f_ref_n, r.final_force_n, r.peak_force_n, r.peak_force_n / rc.f_ref_n, r.late_sign_changes,
              r.late_amplitude_n, r.contact_losses);
  EXPECT_EQ(r.bad_status, 0);
  EXPECT_GT(r.peak_force_n, 1.2 * rc.f_ref_n);         // oscillatory
  EXPECT_NEAR(r.final_force_n, rc.f_ref_n, 0.01);      // converged
  EXPECT_EQ(r.late_sign_changes, 0);                    // no sustained oscillation
  EXPECT_LT(r.late_amplitude_n, 0.05 * 0.5);
}

// Sensor noise of 0.03 N (docs/METHOD.md §Gain's 1-D model) on the raw force: the default law still holds f_d.
TEST(HybridLaw, ClosedLoopWithSensorNoise) {
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  for (double k : {200.0, 2000.0}) {
    RunConfig rc;
    rc.k_n_per_m = k;
    rc.noise_n = 0.03;
    rc.ticks = 600;
    rc.name = "hybrid default, 0.03 N noise";
    const RunResult r = RunClosedLoop(law, rc);
    std::printf("[closed loop] noise k=%.0f: mean true force over the last 100 ticks %.4f N (%.2f%% of f_d)\n", k,
                r.tail_mean_force_n, 100.0 * (r.tail_mean_force_n - 0.5) / 0.5);
    EXPECT_NEAR(r.tail_mean_force_n, 0.5, 0.05 * 0.5);
    EXPECT_LE(r.peak_force_n, 1.2 * 0.5);
    EXPECT_EQ(r.contact_losses, 0);
  }
}

TEST(HybridLaw, StepLimitsScaleWholeStepAndReport) {
  StepLimits l = DefaultStepLimits();
  Vec6 step;
  step << 3e-3, 0, 0, 0, 0.01, 0;
  const Vec6 before = step;
  const double scale = LimitStep(l, &step);
  EXPECT_NEAR(scale, 1.0 / 3.0, 1e-12);
  EXPECT_NEAR(step.head<3>().norm(), 1e-3, 1e-15);
  EXPECT_LT((step - before * scale).norm(), 1e-15);
  // Far from the target the law saturates and says so.
  const HybridLaw law(DefaultHybridParams(), camera::DefaultIntrinsics());
  const Scene sc;
  HybridInput in;
  Vec6 off;
  off << 8e-3, 0, -5e-3, 0, 0, 0;
  sc.Features(law.camera(), sc.X_WT_spot * frames::ExpSE3(off), sc.height_m, &in.s_px, &in.Z_m);
  sc.Features(law.camera(), sc.X_WT_spot, sc.height_m, &in.s_d_px, &in.Z_d_m);
  in.X_RT = sc.X_WR.inverse() * sc.X_WT_spot * frames::ExpSE3(off);
  in.X_RC = sc.X_WR.inverse() * sc.X_WC;
  HybridState st;
  HybridOutput out;
  ASSERT_EQ(law.Step(in, &st, &out), LawStatus::kOk);
  EXPECT_TRUE(out.saturated);
  EXPECT_NEAR(out.step_T.head<3>().norm(), 1e-3, 1e-12);
  EXPECT_EQ(out.phase, ForcePhase::kFree);
}

// (d) The home law converges to the home pose.
TEST(HomeLaw, ConvergesToHome) {
  const HomeLaw law(DefaultHomeParams());
  const Pose X_RT_home = frames::FromPositionRpy(Vec3(0.0, 0.0, -0.10), Vec3(M_PI, 0.0, 0.2));
  Pose X_RT = frames::FromPositionRpy(Vec3(0.03, -0.02, -0.13), Vec3(M_PI - 0.3, 0.2, -0.1));
  HomeOutput out;
  int saturated = 0;
  int n = 0;
  for (; n < 3000; ++n) {
    ASSERT_EQ(law.Step(X_RT, X_RT_home, &out), LawStatus::kOk);
    saturated += out.saturated;
    if (out.position_error_m < 1e-6 && out.rotation_error_rad < 1e-5) break;
    X_RT = out.X_RT_next;
  }
  std::printf("[home law] converged in %d ticks (%.1f s): position error %.2e m, rotation error %.2e rad, %d "
              "saturated ticks\n",
              n, n * 0.033, out.position_error_m, out.rotation_error_rad, saturated);
  EXPECT_LT(out.position_error_m, 1e-6);
  EXPECT_LT(out.rotation_error_rad, 1e-5);
  EXPECT_GT(saturated, 0);
  Pose bad = X_RT;
  bad.translation().x() = NAN;
  EXPECT_EQ(law.Step(X_RT, bad, &out), LawStatus::kBadInput);
  EXPECT_EQ(out.step_T.norm(), 0.0);
}

}  // namespace
}  // namespace hfv::control
