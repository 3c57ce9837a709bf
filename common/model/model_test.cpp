// The bridge from the config to the libraries, on the shipped configs (run from the repository root), and an
// honest check of the default scene: the PSM table, the libraries' tested defaults, the reachability of every
// spot and of home, and what the camera sees.
#include "model/model.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <unistd.h>

#include <Eigen/Eigenvalues>

#include "control/spot_frame.hpp"
#include "kinematics/dvrk_models.hpp"

namespace hfv::model {
namespace {

using frames::Pose;
using frames::Vec3;
using kinematics::JointVector;

constexpr const char* kDefault = "configs/default.pbtxt";
constexpr const char* kParity = "configs/parity.pbtxt";
constexpr double kPi = M_PI;

void ExpectSameJoint(const kinematics::DhJoint& a, const kinematics::DhJoint& b, double tol) {
  SCOPED_TRACE(a.name);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.type, b.type);
  EXPECT_NEAR(a.alpha_rad, b.alpha_rad, tol);
  EXPECT_NEAR(a.a_m, b.a_m, tol);
  EXPECT_NEAR(a.theta_rad, b.theta_rad, tol);
  EXPECT_NEAR(a.d_m, b.d_m, tol);
  EXPECT_NEAR(a.offset, b.offset, tol);
  EXPECT_NEAR(a.lower, b.lower, tol);
  EXPECT_NEAR(a.upper, b.upper, tol);
  EXPECT_NEAR(a.velocity_max, b.velocity_max, tol);
}

Pose Fk(const kinematics::ChainModel& model, const JointVector& q) {
  kinematics::ChainData data(model);
  EXPECT_EQ(kinematics::ForwardKinematics(model, q, data), kinematics::KinematicsStatus::kOk);
  return data.X_BT;
}

JointVector Q(std::initializer_list<double> v) {
  JointVector q(static_cast<int>(v.size()));
  int i = 0;
  for (double x : v) q[i++] = x;
  return q;
}

// ----- the PSM table: docs/METHOD.md §Facts and the kinematics library's fixture -------------------------------

TEST(Model, PsmFromConfigReproducesTheMethodTableAndEqualsFactory) {
  const config::System s = config::LoadSystemConfig(kDefault);
  const kinematics::ChainParameters p = MakePsmParameters(s);
  const kinematics::ChainParameters f = kinematics::PsmClassicLndParameters();
  ASSERT_EQ(p.joints.size(), f.joints.size());
  for (size_t i = 0; i < p.joints.size(); ++i) ExpectSameJoint(p.joints[i], f.joints[i], 0.0);  // exactly
  EXPECT_LT((p.X_NT.matrix() - f.X_NT.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(p.jaw.present, f.jaw.present);
  EXPECT_EQ(p.jaw.name, f.jaw.name);
  EXPECT_EQ(p.jaw.lower_rad, f.jaw.lower_rad);
  EXPECT_EQ(p.jaw.upper_rad, f.jaw.upper_rad);
  EXPECT_EQ(p.jaw.velocity_max_rad_s, f.jaw.velocity_max_rad_s);

  const kinematics::ChainModel psm(p);
  const Pose A = Fk(psm, Q({0, 0, 0.12, 0, 0, 0}));
  EXPECT_LT((A.translation() - Vec3(0, 0, -0.1237)).norm(), 1e-12);
  frames::Mat3 R;
  R << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  EXPECT_LT((A.linear() - R).norm(), 1e-12);
  const Pose B = Fk(psm, Q({0.2, -0.1, 0.12, 0, 0, 0}));
  EXPECT_LT((B.translation() - Vec3(0.02445, 0.01235, -0.12063)).norm(), 1e-5);
  // The closed form of the first three joints (docs/METHOD.md §Facts): wrist point r (s1 c2, -s2, -c1 c2) with
  // r = q3 - 0.0156, the tip 0.0193 m further along the shaft.
  const double q1 = 0.2, q2 = -0.1, r = 0.12 - 0.0156;
  const Vec3 shaft(std::sin(q1) * std::cos(q2), -std::sin(q2), -std::cos(q1) * std::cos(q2));
  EXPECT_LT((B.translation() - (r + 0.0193) * shaft).norm(), 1e-4);
}

TEST(Model, EcmCameraAndTickEqualTheLibraryDefaults) {
  const config::System s = config::LoadSystemConfig(kDefault);
  const kinematics::ChainParameters p = MakeEcmParameters(s);
  const kinematics::ChainParameters f = kinematics::EcmClassicParameters(config::ToIsometry(s.ecm().x_kc()));
  ASSERT_EQ(p.joints.size(), f.joints.size());
  for (size_t i = 0; i < p.joints.size(); ++i) ExpectSameJoint(p.joints[i], f.joints[i], 1e-14);
  EXPECT_FALSE(p.jaw.present);
  EXPECT_LT((p.X_NT.matrix() - f.X_NT.matrix()).cwiseAbs().maxCoeff(), 1e-15);

  const camera::Intrinsics k = MakeIntrinsics(s), d = camera::DefaultIntrinsics();
  EXPECT_EQ(k.width_px, d.width_px);
  EXPECT_EQ(k.height_px, d.height_px);
  EXPECT_EQ(k.fx_px, d.fx_px);
  EXPECT_EQ(k.fy_px, d.fy_px);
  EXPECT_EQ(k.cx_px, d.cx_px);  // 319.5: the centre of a 640 px row with pixel centres at integers
  EXPECT_EQ(k.cy_px, d.cy_px);
  EXPECT_NEAR(MakeTick_s(s), kinematics::kDefaultTick_s, 1e-15);
}

// ----- the laws' and the IK's parameters equal the libraries' tested defaults --------------------------------

// Field by field: the control library's closed-loop acceptance (control_test: image error < 0.1 px, force within
// 2 % of f_d at 200, 500, 2000 N/m, with DefaultHybridParams and DefaultIntrinsics) then holds for the config.
void ExpectSameHybrid(const control::HybridParams& a, const control::HybridParams& b) {
  EXPECT_EQ(a.gain_T, b.gain_T);
  EXPECT_EQ(a.compliance_S, b.compliance_S);
  EXPECT_EQ(a.f_d_S, b.f_d_S);
  EXPECT_EQ(a.X_TS.matrix(), b.X_TS.matrix());
  EXPECT_EQ(a.force_mode, b.force_mode);
  EXPECT_EQ(a.depth_choice, b.depth_choice);
  EXPECT_EQ(a.pinv_damping, b.pinv_damping);
  EXPECT_NEAR(a.tick_s, b.tick_s, 1e-15);  // 0.001 s x 33 vs 0.033 s: equal to rounding
  EXPECT_EQ(a.approach_distance_m, b.approach_distance_m);
  EXPECT_EQ(a.approach_speed_mps, b.approach_speed_mps);
  EXPECT_EQ(a.approach_start_servo_px, b.approach_start_servo_px);
  EXPECT_EQ(a.contact_threshold_ratio, b.contact_threshold_ratio);
  EXPECT_EQ(a.contact_threshold_min_n, b.contact_threshold_min_n);
  EXPECT_EQ(a.integral_gain_m_per_n, b.integral_gain_m_per_n);
  EXPECT_EQ(a.max_force_offset_m, b.max_force_offset_m);
  EXPECT_EQ(a.tilt_gain, b.tilt_gain);
  EXPECT_EQ(a.limits.max_translation_m, b.limits.max_translation_m);
  EXPECT_EQ(a.limits.max_rotation_rad, b.limits.max_rotation_rad);
}

TEST(Model, ControllerEqualsTheControlLibrarysTestedDefaults) {
  const Scene scene = LoadScene(kDefault);
  ExpectSameHybrid(scene.hybrid, control::DefaultHybridParams());
  EXPECT_TRUE(scene.hybrid.use_sensor_to_camera_transform);
  const control::HybridLaw law(scene.hybrid, scene.intrinsics);  // constructs (validates)
  ExpectSameHybrid(law.params(), control::DefaultHybridParams());

  const control::HomeParams home = control::DefaultHomeParams();
  EXPECT_EQ(scene.home.gain_T, home.gain_T);
  EXPECT_EQ(scene.home.limits.max_translation_m, home.limits.max_translation_m);
  EXPECT_EQ(scene.home.limits.max_rotation_rad, home.limits.max_rotation_rad);
  EXPECT_NO_THROW(control::HomeLaw{scene.home});
}

TEST(Model, IkOptionsEqualTheIkLibrarysTestedDefaults) {
  const Scene scene = LoadScene(kDefault);
  const ik::IkOptions d;  // what ik_test's 1000-target acceptance runs with
  const ik::IkOptions& o = scene.ik.options;
  EXPECT_EQ(scene.ik.mode, IkMode::kConverge);
  EXPECT_EQ(o.max_iterations, d.max_iterations);
  EXPECT_EQ(o.tolerance_position_m, d.tolerance_position_m);
  EXPECT_EQ(o.tolerance_rotation_rad, d.tolerance_rotation_rad);
  EXPECT_EQ(o.gain, d.gain);
  EXPECT_EQ(o.rotation_weight_m, d.rotation_weight_m);
  EXPECT_EQ(o.singular_value_threshold, d.singular_value_threshold);
  EXPECT_EQ(o.damping_max, d.damping_max);
  EXPECT_EQ(o.max_step_revolute_rad, d.max_step_revolute_rad);
  EXPECT_EQ(o.max_step_prismatic_m, d.max_step_prismatic_m);
  EXPECT_EQ(o.stall_iterations, d.stall_iterations);
  EXPECT_EQ(o.stall_improvement, d.stall_improvement);
  // ik_test's displacement-cap case uses one default tick.
  EXPECT_NEAR(o.displacement_cap_tick_s, kinematics::kDefaultTick_s, 1e-15);
}

// ----- the default scene ------------------------------------------------------------------------------------

// IK of a target from a seed, to convergence (a configure-time solve: no per-tick displacement cap).
struct Solved {
  ik::IkStatus status;
  JointVector q;
  double position_m = 0.0, rotation_rad = 0.0;  // residuals recomputed from FK
};
Solved SolveFrom(const Scene& scene, const Pose& X_RT, const JointVector& seed) {
  ik::IkOptions options = scene.ik.options;
  options.displacement_cap_tick_s = 0.0;
  ik::IkWorkspace ws(scene.psm);
  Solved out;
  out.q.resize(scene.psm.NumJoints());
  out.status = ik::Solve(scene.psm, options, X_RT, seed, ws, out.q);
  const frames::Vec6 e = frames::PoseErrorInBase(Fk(scene.psm, out.q), X_RT);
  out.position_m = e.head<3>().norm();
  out.rotation_rad = e.tail<3>().norm();
  return out;
}

TEST(DefaultScene, EverySpotIsReachableFromHomeWithTheToolAlongTheNormal) {
  const Scene scene = LoadScene(kDefault);
  ASSERT_EQ(scene.X_WS.size(), 5u);
  const double insertion_min = config::LoadSystemConfig(kDefault).psm().working_insertion_min_m();
  for (size_t i = 0; i < scene.X_WS.size(); ++i) {
    SCOPED_TRACE("spot " + std::to_string(i));
    const Pose& X_WS = scene.X_WS[i];
    // The touchdown pose: tip on the spot, tool z into the skin (down), tool x at the configured yaw.
    EXPECT_LT((X_WS.linear().col(2) - Vec3(0, 0, -1)).norm(), 1e-12);
    EXPECT_NEAR(X_WS.translation().z(), 0.0, 1e-15);
    const Pose X_RT = scene.X_RT_touchdown(i);
    const Solved r = SolveFrom(scene, X_RT, scene.q_home);
    const JointVector& q = r.q;
    std::printf("spot %zu at (%+.3f, %+.3f) m: q = (%+.5f, %+.5f, %.5f m, %+.5f, %+.5f, %+.5f), %d iterations, "
                "residual %.1e m %.1e rad\n",
                i, X_WS.translation().x(), X_WS.translation().y(), q[0], q[1], q[2], q[3], q[4], q[5],
                r.status.iterations, r.position_m, r.rotation_rad);
    EXPECT_TRUE(r.status.converged) << ik::ToString(r.status.reason);
    EXPECT_LE(r.position_m, 1e-6);
    EXPECT_LE(r.rotation_rad, 1e-5);
    EXPECT_TRUE(kinematics::WithinLimits(scene.psm, q)) << q.transpose();
    EXPECT_FALSE(r.status.joint_limit_active);
    EXPECT_GE(q[2], std::max(0.03, insertion_min));
    EXPECT_LE(q[2], scene.psm.Joint(2).upper - 0.05);
    // Wrist (pitch, yaw) well inside +-1.396 rad, and the pitch of the outer arm inside its +-0.925 rad.
    EXPECT_LT(std::abs(q[4]), 0.5 * scene.psm.Joint(4).upper);
    EXPECT_LT(std::abs(q[5]), 0.5 * scene.psm.Joint(5).upper);
    EXPECT_LT(std::abs(q[1]), 0.5 * scene.psm.Joint(1).upper);
    EXPECT_LT(std::abs(q[3]), 0.5);  // the configured tool yaw needs (almost) no roll
  }
}

TEST(DefaultScene, HomeIsReachableAndAboveTheSkin) {
  const Scene scene = LoadScene(kDefault);
  EXPECT_TRUE(kinematics::WithinLimits(scene.psm, scene.q_home));
  // Home's pose reached by IK from a seed one tick of motion away (about 0.17 rad, 13 mm at the caps).
  JointVector seed = scene.q_home;
  seed[0] += 0.1;
  seed[1] -= 0.1;
  seed[2] += 0.01;
  seed[4] += 0.1;
  const Solved r = SolveFrom(scene, scene.X_RT_home, seed);
  EXPECT_TRUE(r.status.converged);
  EXPECT_LE(r.position_m, 1e-6);
  EXPECT_LE(r.rotation_rad, 1e-5);
  const Pose X_WT = scene.X_WR * scene.X_RT_home;
  const double plate_z = (X_WT * Vec3(0, 0, -scene.landmarks.marker_height_m)).z();
  std::printf("home: q = (%+.5f, %+.5f, %.5f m, %+.5f, %+.5f, %+.5f), tip at (%+.4f, %+.4f, %.4f) m in W, plate "
              "at z = %.4f m\n",
              scene.q_home[0], scene.q_home[1], scene.q_home[2], scene.q_home[3], scene.q_home[4], scene.q_home[5],
              X_WT.translation().x(), X_WT.translation().y(), X_WT.translation().z(), plate_z);
  EXPECT_GT(X_WT.translation().z(), 0.01);  // the tip is clear of the skin top (z = 0)
  EXPECT_GE(scene.q_home[2], 0.03);
  EXPECT_LT((X_WT.linear().col(2) - Vec3(0, 0, -1)).norm(), 1e-9);  // tool vertical, pointing down
}

struct PixelRange {
  double u_min = 1e9, u_max = -1e9, v_min = 1e9, v_max = -1e9, z_min = 1e9, z_max = -1e9;
  void Add(const camera::Vec2& uv, double z) {
    u_min = std::min(u_min, uv.x());
    u_max = std::max(u_max, uv.x());
    v_min = std::min(v_min, uv.y());
    v_max = std::max(v_max, uv.y());
    z_min = std::min(z_min, z);
    z_max = std::max(z_max, z);
  }
};

TEST(DefaultScene, CameraSeesEveryQuartetInsideTheImageAtWorkingDistance) {
  const Scene scene = LoadScene(kDefault);
  const camera::PinholeCamera cam(scene.intrinsics);
  const Pose X_CW = scene.X_WC.inverse();
  const double margin_px = 20;  // > a landmark's ~6 px image radius plus blur
  const LandmarkGeometry& lm = scene.landmarks;
  std::printf("camera at (%+.4f, %+.4f, %.4f) m in W, optical axis (%+.3f, %+.3f, %+.3f)\n",
              scene.X_WC.translation().x(), scene.X_WC.translation().y(), scene.X_WC.translation().z(),
              scene.X_WC.linear()(0, 2), scene.X_WC.linear()(1, 2), scene.X_WC.linear()(2, 2));
  auto add = [&](const Vec3& p_W, PixelRange* range, const std::string& what) {
    const Vec3 p_C = X_CW * p_W;
    camera::Vec2 uv;
    ASSERT_EQ(cam.Project(p_C, &uv), camera::ProjectStatus::kOk) << what;
    EXPECT_GE(p_C.z(), 0.05) << what;  // working distance 0.05-0.15 m (docs/METHOD.md §Facts)
    EXPECT_LE(p_C.z(), 0.15) << what;
    EXPECT_GE(uv.x(), margin_px) << what;
    EXPECT_LE(uv.x(), scene.intrinsics.width_px - 1 - margin_px) << what;
    EXPECT_GE(uv.y(), margin_px) << what;
    EXPECT_LE(uv.y(), scene.intrinsics.height_px - 1 - margin_px) << what;
    range->Add(uv, p_C.z());
  };
  PixelRange all;
  for (size_t i = 0; i < scene.X_WS.size(); ++i) {
    const Pose& X_WS = scene.X_WS[i];
    PixelRange skin, ee;
    for (const Vec3& p : lm.SkinCornersInWorld(X_WS)) add(p, &skin, "skin quartet of spot " + std::to_string(i));
    // End-effector quartet with the tip on the spot (X_WT = X_WS) and 3 mm above it (the approach start); the
    // images s_d for a told marker height off by +-2 mm (docs/METHOD.md §Bar) lie between these lifts.
    for (double lift : {-0.002, 0.0, 0.002, 0.003}) {
      const Pose X_WT = X_WS * Eigen::Translation3d(0, 0, -lift);
      for (const Vec3& p_T : lm.CornersInTool(lm.marker_height_m)) {
        add(X_WT * p_T, &ee, "end-effector quartet at spot " + std::to_string(i) + ", lift " + std::to_string(lift));
      }
    }
    // The plate seen at an angle, not edge-on: camera ray to the plate centre vs the plate normal (-z_T, up).
    const Vec3 plate_W = X_WS * Vec3(0, 0, -lm.marker_height_m);
    const Vec3 ray = (plate_W - scene.X_WC.translation()).normalized();
    const Vec3 normal = -X_WS.linear().col(2);
    const double angle_deg = std::acos(std::abs(ray.dot(normal))) * 180.0 / kPi;
    EXPECT_LT(angle_deg, 60.0) << "spot " << i;
    std::printf("spot %zu: skin quartet u [%.1f, %.1f] v [%.1f, %.1f] px, depth [%.4f, %.4f] m; end effector "
                "(lift -2..+3 mm) u [%.1f, %.1f] v [%.1f, %.1f] px, depth [%.4f, %.4f] m; ray-to-plate-normal "
                "%.1f deg\n",
                i, skin.u_min, skin.u_max, skin.v_min, skin.v_max, skin.z_min, skin.z_max, ee.u_min, ee.u_max, ee.v_min,
                ee.v_max, ee.z_min, ee.z_max, angle_deg);
    for (const PixelRange* r : {&skin, &ee}) {
      all.Add({r->u_min, r->v_min}, r->z_min);
      all.Add({r->u_max, r->v_max}, r->z_max);
    }
  }
  // The end-effector quartet at home.
  PixelRange home;
  const Pose X_WT_home = scene.X_WR * scene.X_RT_home;
  for (const Vec3& p_T : lm.CornersInTool(lm.marker_height_m)) add(X_WT_home * p_T, &home, "end-effector quartet at home");
  std::printf("home: end effector u [%.1f, %.1f] v [%.1f, %.1f] px, depth [%.4f, %.4f] m\n", home.u_min, home.u_max,
              home.v_min, home.v_max, home.z_min, home.z_max);
  std::printf("all spots: u [%.1f, %.1f] v [%.1f, %.1f] px, depth [%.4f, %.4f] m\n", all.u_min, all.u_max, all.v_min,
              all.v_max, all.z_min, all.z_max);
}

// ----- the parity profile and errors ------------------------------------------------------------------------

TEST(Model, ParityLoadsIntoAScene) {
  const Scene scene = LoadScene(kParity);
  EXPECT_EQ(scene.name, "parity");
  EXPECT_EQ(scene.ik.mode, IkMode::kSingleStep);
  ASSERT_EQ(scene.ik.alpha.size(), 6);
  EXPECT_DOUBLE_EQ(scene.ik.alpha[3], 0.063 * 1.2);
  EXPECT_EQ(scene.ik.alpha[5], 0.0);
  EXPECT_EQ(scene.hybrid.force_mode, control::ForceMode::kProportional);
  EXPECT_EQ(scene.hybrid.depth_choice, camera::DepthChoice::kCurrent);
  EXPECT_EQ(scene.hybrid.f_d_S[2], 0.0);
  EXPECT_EQ(scene.hybrid.compliance_S[0], 0.5);
  EXPECT_FALSE(scene.hybrid.use_sensor_to_camera_transform);  // the parity profile's "no W" reaches the law
  // Same scene as the default.
  const Scene d = LoadScene(kDefault);
  EXPECT_TRUE(d.hybrid.use_sensor_to_camera_transform);
  EXPECT_TRUE(control::HybridLaw(scene.hybrid, scene.intrinsics).params().use_sensor_to_camera_transform == false);
  EXPECT_EQ(scene.X_WC.matrix(), d.X_WC.matrix());
  EXPECT_EQ(scene.q_home, d.q_home);
  EXPECT_EQ(scene.X_WS.size(), d.X_WS.size());
}

// The parity profile's tool tilt. Its wrist yaw q6 is frozen (ik.alpha_6 = 0), and the exact touchdown on an
// off-centre spot needs it: the outer yaw q1 tilts the shaft along the suture line and only q6 turns the jaw back
// (q6 = -q1), so with q6 frozen those spot poses, and the plate image s_d that fixes all six axes of the plate, are
// out of the arm's reach.
TEST(Model, ParityOffCentreTouchdownNeedsTheFrozenWristYaw) {
  const Scene scene = LoadScene(kParity);
  ik::IkOptions o = scene.ik.options;
  o.max_iterations = 200;
  o.displacement_cap_tick_s = 0.0;
  ik::IkWorkspace ws(scene.psm);
  JointVector q(6);
  for (size_t i = 0; i < 4; ++i) {
    SCOPED_TRACE("spot " + std::to_string(i));
    ASSERT_TRUE(ik::Solve(scene.psm, o, scene.X_RT_touchdown(i), scene.q_home, ws, q).converged);
    std::printf("parity spot %zu touchdown: q1 %.4f rad, q6 %.4f rad\n", i, q[0], q[5]);
    EXPECT_NEAR(q[5], -q[0], 1e-4);
    if (i != 2) {
      EXPECT_GT(std::abs(q[5]), 0.1);  // spot 2, under the RCM, is the only one q6 = 0 reaches
    }
  }
}

// The parity loop in one process, for the tests below: the end-effector plate's image projected from the tool
// pose (the profile's oracle features and truth depths), s_d with the tip on the true spot frame (what the
// controller computes from the oracle's estimate), the hybrid law, one ik::StepOnce per tick, and the joints
// taken as commanded (the sim's servos track a tick's command within the tick). No skin: f_S = 0.
struct ParitySpotRun {
  double exit_s = -1.0;  // sim time of the first servo error at or under task.servo_error_threshold_px; -1: none
  double worst_px = 0.0;  // the largest servo error
  double tilt_deg = 0.0;  // the tool axis to the spot's normal at the exit [deg]
};
ParitySpotRun RunParitySpot(const Scene& scene, const config::System& system, size_t spot, bool tilt_in_law,
                            double max_s) {
  const control::HybridLaw law(scene.hybrid, scene.intrinsics);
  const camera::PinholeCamera camera(scene.intrinsics);
  control::SpotPattern pattern;
  for (size_t i = 0; i < 4; ++i) pattern.corners_m[i] = scene.landmarks.corners_P[i].head<2>();
  pattern.sphere_radius_m = scene.landmarks.sphere_radius_m;
  pattern.told_marker_height_m = scene.landmarks.told_marker_height_m;
  const auto plate_T = scene.landmarks.CornersInTool(scene.landmarks.marker_height_m);
  const Pose X_CR = scene.X_RC.inverse();
  control::HybridInput in;
  EXPECT_TRUE(control::PlateOnSpot(camera, scene.X_WC.inverse() * scene.X_WS[spot], pattern, &in.s_d_px, &in.Z_d_m));
  in.X_RC = scene.X_RC_told;
  in.use_axis_target = !tilt_in_law;  // as hfv-controller runs the profile: the tilt step is orientation_gain = 0
  in.axis_target_R = scene.X_WR.linear().transpose() * scene.X_WS[spot].linear().col(2);
  kinematics::ChainData chain(scene.psm);
  ik::IkWorkspace ws(scene.psm);
  JointVector q = scene.q_home, q_next(6);
  control::HybridState state;
  ParitySpotRun run;
  for (int n = 0; n * scene.tick_s <= max_s; ++n) {
    kinematics::ForwardKinematics(scene.psm, q, chain);
    in.X_RT = chain.X_BT;
    for (size_t i = 0; i < 4; ++i) {
      const Vec3 p_C = X_CR * (in.X_RT * plate_T[i]);
      camera::SphereImage image;
      if (camera::ProjectSphere(camera, p_C, scene.landmarks.sphere_radius_m, &image) != camera::SphereStatus::kOk) {
        run.worst_px = INFINITY;  // the plate left the camera's half space
        return run;
      }
      in.s_px.segment<2>(2 * i) = image.centre_centred_px;
      in.Z_m[i] = p_C.z();
    }
    control::HybridOutput out;
    if (law.Step(in, &state, &out) != control::LawStatus::kOk) {
      run.worst_px = INFINITY;
      return run;
    }
    run.worst_px = std::max(run.worst_px, out.servo_error_rms_px);
    if (out.servo_error_rms_px <= system.task().servo_error_threshold_px()) {
      run.exit_s = n * scene.tick_s;
      run.tilt_deg = std::acos(std::clamp(in.X_RT.linear().col(2).dot(in.axis_target_R.normalized()), -1.0, 1.0)) *
                     180.0 / kPi;
      return run;
    }
    ik::StepOnce(scene.psm, scene.ik.options, out.X_RT_next, q, scene.ik.alpha, ws, q_next);
    q = q_next;
  }
  return run;
}

// Why the profile keeps the tilt out of the image law. The report's law turned wx, wy by the image law at
// k_t = 0.315 (it servoed a hidden dummy the arm followed, not the arm's own landmarks); on the arm's own
// landmarks, through one IK step per tick with q6 frozen, that six-axis law is unstable: linearised, the tick's
// twist is diag(alpha) J^-1 K applied to the pose error (K = k_t in tool axes), and with alpha_6 = 0 that map has
// an eigenvalue of negative real part (with q6 free, none). On spot 0 the tool then tumbles and never exits,
// while with the tilt left to the arm (the profile as it runs) it reaches the 3 px exit in about two minutes, its
// tool tilted with the shaft.
TEST(Model, ParityTiltStaysOutOfTheImageLaw) {
  const config::System system = config::LoadSystemConfig(kParity);
  const Scene scene(system);
  EXPECT_EQ(scene.hybrid.tilt_gain, 0.0);
  EXPECT_EQ(scene.ik.alpha[5], 0.0);
  kinematics::ChainData chain(scene.psm);
  ASSERT_EQ(kinematics::ComputeJacobian(scene.psm, scene.q_home, chain), kinematics::KinematicsStatus::kOk);
  const Eigen::Matrix<double, 6, 6> J = chain.J_T.leftCols(6);
  Eigen::Matrix<double, 6, 6> R = Eigen::Matrix<double, 6, 6>::Zero();
  R.topLeftCorner<3, 3>() = chain.X_BT.linear();
  R.bottomRightCorner<3, 3>() = chain.X_BT.linear();
  auto min_real = [&](const Eigen::Matrix<double, 6, 1>& alpha) {
    const Eigen::Matrix<double, 6, 6> M =
        alpha.asDiagonal() * J.inverse() * R * scene.hybrid.gain_T.asDiagonal() * R.transpose() * J;
    const Eigen::EigenSolver<Eigen::Matrix<double, 6, 6>> es(M);
    double m = INFINITY;
    for (int i = 0; i < 6; ++i) {
      if (std::abs(es.eigenvalues()[i]) > 1e-12) m = std::min(m, es.eigenvalues()[i].real());
    }
    return m;
  };
  const Eigen::Matrix<double, 6, 1> alpha = scene.ik.alpha.head<6>();
  Eigen::Matrix<double, 6, 1> alpha_q6_free = alpha;
  alpha_q6_free[5] = alpha[4];
  std::printf("six-axis law at home: smallest real part of the loop's eigenvalues %.2e per tick (q6 frozen), "
              "%.2e (q6 at alpha_5)\n",
              min_real(alpha), min_real(alpha_q6_free));
  EXPECT_LT(min_real(alpha), -1e-4);
  EXPECT_GT(min_real(alpha_q6_free), 0.0);

  // The profile as it runs: each off-centre spot reaches the exit, its tool tilted with the shaft by q1.
  ik::IkOptions o = scene.ik.options;
  o.max_iterations = 200;
  o.displacement_cap_tick_s = 0.0;
  ik::IkWorkspace ws(scene.psm);
  JointVector q(6);
  for (size_t spot : {0, 1, 3}) {
    SCOPED_TRACE("spot " + std::to_string(spot));
    ASSERT_TRUE(ik::Solve(scene.psm, o, scene.X_RT_touchdown(spot), scene.q_home, ws, q).converged);
    const ParitySpotRun kept = RunParitySpot(scene, system, spot, /*tilt_in_law=*/false, 600.0);
    std::printf("parity spot %zu, tilt left to the arm: exit at %.2f s, tool axis %.1f deg off the normal "
                "(q1 %.1f deg)\n", spot, kept.exit_s, kept.tilt_deg, std::abs(q[0]) * 180.0 / kPi);
    EXPECT_GT(kept.exit_s, 95.0);
    EXPECT_LT(kept.exit_s, 135.0);
    EXPECT_NEAR(kept.tilt_deg, std::abs(q[0]) * 180.0 / kPi, 1.0);
  }
  const ParitySpotRun six = RunParitySpot(scene, system, 0, /*tilt_in_law=*/true, 600.0);
  std::printf("parity spot 0, six-axis law: exit %.2f s, worst servo error %.0f px\n", six.exit_s, six.worst_px);
  EXPECT_LT(six.exit_s, 0.0) << "the six-axis law reached the exit";
  EXPECT_GT(six.worst_px, 1000.0) << "the six-axis law did not diverge";
}

// Runs f expecting a ConfigError; returns its single issue's path and the whole message.
template <class F>
std::pair<std::string, std::string> ErrorOf(F&& f) {
  try {
    f();
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.Issues().size(), 1u);
    std::printf("%s\n", e.what());
    return {e.Issues().empty() ? "" : e.Issues()[0].field_path, e.what()};
  }
  ADD_FAILURE() << "no ConfigError";
  return {"", ""};
}

TEST(Model, RejectedValuesNameTheConfigField) {
  const config::System base = config::LoadSystemConfig(kDefault);
  {  // the control library requires approach distance <= the force offset bound
    config::System s = base;
    s.mutable_controller()->set_approach_zone_m(0.01);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "controller.max_force_offset_m") << what;
    EXPECT_NE(what.find("profile 'default': controller.max_force_offset_m: rejected by hfv::control"), std::string::npos)
        << what;
  }
  {  // CONVERGE takes one scalar gain
    config::System s = base;
    s.mutable_ik()->set_alpha(3, 0.5);
    const auto [path, what] = ErrorOf([&] { MakeIkConfig(s); });
    EXPECT_EQ(path, "ik.alpha[3]") << what;
  }
  {  // a prismatic joint's fixed d lives in its offset
    config::System s = base;
    s.mutable_psm()->mutable_joints(2)->set_d_m(0.01);
    const auto [path, what] = ErrorOf([&] { MakePsmParameters(s); });
    EXPECT_EQ(path, "psm.joints[2].d_m") << what;
  }
  {  // an index of a vector field maps onto the config's repeated field
    config::System s = base;
    s.mutable_controller()->set_k_t(4, 2.5);  // outside the schema too; the bridge names it all the same
    const auto [path, what] = ErrorOf([&] { MakeHybridParams(s); });
    EXPECT_EQ(path, "controller.k_t[4]") << what;
  }
  {  // a pose out of reach
    config::System s = base;
    s.mutable_home()->mutable_x_rt()->mutable_position()->set_z_m(-0.5);  // 0.5 m below the RCM: out of reach
    s.mutable_home()->mutable_x_rt()->mutable_rpy()->set_roll_rad(kPi);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "home.x_rt") << what;
  }
  {  // a spot where the camera would lose the tool (a scene the first campaign drew: spot 0's end-effector
     // quartet at touchdown reaches the left border of the image)
    config::System s = base;
    auto* line = s.mutable_spots()->mutable_line();
    line->mutable_centre()->set_x_m(-0.0047);
    line->mutable_centre()->set_y_m(-0.0021);
    line->set_direction_rad(-0.1886);
    s.mutable_ecm()->set_joint_positions(0, 0.0299);
    s.mutable_ecm()->set_joint_positions(1, -0.3188);
    s.mutable_task()->set_spots_to_visit(2);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "spots") << what;
    EXPECT_NE(what.find("spot 0: a landmark of the end-effector quartet at touchdown reaches 2.08 px beyond the image border"), std::string::npos)
        << what;
    // Spots 2..4 of that layout are in view: visiting only them is accepted (the line reversed, so that they come
    // first, and 3 of its 5 spots visited).
    line->set_direction_rad(-0.1886 + kPi);
    s.mutable_task()->set_spots_to_visit(3);
    EXPECT_NO_THROW(Scene{s});
  }
  {  // LoadScene names the file
    config::System s = base;
    s.mutable_controller()->set_approach_zone_m(0.01);
    const std::string file = ::testing::TempDir() + "model_test_bad_" + std::to_string(::getpid()) + ".pbtxt";
    std::ofstream(file) << config::ToText(s);
    const auto [path, what] = ErrorOf([&] { LoadScene(file); });
    // Caught by the config library's cross-field check, with the file's line.
    EXPECT_EQ(path, "controller.max_force_offset_m") << what;
    EXPECT_EQ(what.rfind(file + ":", 0), 0u) << what;
    EXPECT_NE(what.find("controller.max_force_offset_m = 0.0048: expected >= controller.approach_zone_m"),
              std::string::npos)
        << what;
    std::remove(file.c_str());
  }
}

TEST(Model, EcmViewShipsTheLawsDefaultsOffAndNamesRejectedFields) {
  const config::System base = config::LoadSystemConfig(kDefault);
  ASSERT_TRUE(base.has_ecm_view());
  EXPECT_FALSE(base.ecm_view().enabled());  // every existing scene keeps a fixed endoscope
  const Scene scene(base);
  EXPECT_FALSE(scene.ecm_moves);
  // The shipped values are the law's tested defaults, but the working distance, which is the default camera's
  // 0.117 m to the middle spot within the depth deadband; max_dt_s is the tick.
  const ecm::EcmViewLawParams d;
  const ecm::EcmViewLawParams& p = scene.ecm_view;
  EXPECT_EQ(p.region_u_min, d.region_u_min);
  EXPECT_EQ(p.region_v_max, d.region_v_max);
  EXPECT_EQ(p.deadband_px, d.deadband_px);
  EXPECT_EQ(p.border_margin_px, d.border_margin_px);
  EXPECT_EQ(p.image_gain_per_s, d.image_gain_per_s);
  EXPECT_EQ(p.velocity_max, d.velocity_max);
  EXPECT_EQ(p.acceleration_max, d.acceleration_max);
  EXPECT_EQ(p.blocked_fraction, d.blocked_fraction);
  EXPECT_EQ(p.max_dt_s, scene.tick_s);
  EXPECT_NEAR(p.working_distance_m, 0.115, 1e-12);
  for (int i = 0; i < ecm::kEcmJoints; ++i) EXPECT_LT(p.velocity_max[i], scene.ecm.VelocityLimits()[i]) << i;
  {  // a cap at the ECM joint's own cap (0.2 m/s for the insertion)
    config::System s = base;
    s.mutable_ecm_view()->set_velocity_max(2, 0.2);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "ecm_view.velocity_max[2]") << what;
    EXPECT_NE(what.find("rejected by hfv::ecm"), std::string::npos) << what;
  }
  {  // a region inside out, with the view off: checked all the same
    config::System s = base;
    s.mutable_ecm_view()->set_region_v_min(0.8);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "ecm_view.region_v_max") << what;
  }
  {  // a gain the tick cannot carry (gain x tick >= 1; outside the schema too, the bridge names it all the same)
    config::System s = base;
    s.mutable_ecm_view()->set_image_gain_per_s(31.0);
    const auto [path, what] = ErrorOf([&] { Scene{s}; });
    EXPECT_EQ(path, "ecm_view.image_gain_per_s") << what;
  }
  {  // no block: the law's defaults, nothing checked, nothing moves
    config::System s = base;
    s.clear_ecm_view();
    const Scene none(s);
    EXPECT_FALSE(none.ecm_moves);
    EXPECT_EQ(none.ecm_view.working_distance_m, d.working_distance_m);
  }
}

// Nine spots over 120 mm: no single view holds them, so the fixed endoscope is refused naming the spots; with the
// view law on, each spot is checked from the endoscope aimed at it, and the scene loads. The oracle's spot frames are
// fixed in the camera, so it cannot go with a moving endoscope.
TEST(Model, AWideLineNeedsTheMovingEndoscope) {
  config::System s = config::LoadSystemConfig(kDefault);
  s.mutable_spots()->mutable_line()->set_count(9);
  s.mutable_skin()->set_size_x_m(0.16);
  const std::vector<double> q = {-0.1974, -0.3159, 0.04, 0.0};
  for (int i = 0; i < 4; ++i) s.mutable_ecm()->set_joint_positions(i, q[static_cast<size_t>(i)]);
  s.mutable_ecm_view()->set_enabled(false);
  const auto [path, what] = ErrorOf([&] { Scene{s}; });
  EXPECT_EQ(path, "spots") << what;
  EXPECT_NE(what.find("ecm_view.enabled"), std::string::npos) << what;
  s.mutable_ecm_view()->set_enabled(true);
  const Scene moving(s);
  EXPECT_TRUE(moving.ecm_moves);
  EXPECT_EQ(moving.X_WS.size(), 9u);
  // Told pose at the start joints: the told calibration itself; elsewhere the encoders' motion on top of it.
  EXPECT_TRUE(moving.ToldCameraInR(moving.X_EC0).isApprox(moving.X_RC_told, 0.0));
  kinematics::JointVector q_aim;
  ASSERT_TRUE(AimEcmAt(moving.ecm, moving.X_WE, moving.q_ecm, moving.X_WS[8].translation(), &q_aim));
  kinematics::ChainData d(moving.ecm);
  kinematics::ForwardKinematics(moving.ecm, q_aim, d);
  const frames::Vec3 p_C = (moving.X_WE * d.X_BT).inverse() * moving.X_WS[8].translation();
  EXPECT_LT(std::hypot(p_C.x(), p_C.y()) / p_C.z(), 1e-6) << "spot 8 on the optical axis";
  const frames::Pose X_RC_aim = moving.ToldCameraInR(d.X_BT);
  EXPECT_LT((X_RC_aim.translation() - moving.X_WR.inverse() * (moving.X_WE * d.X_BT).translation()).norm(), 1e-12)
      << "no told error here: the told pose is the true one";
  s.mutable_features()->set_source(config::ORACLE);
  const auto [opath, owhat] = ErrorOf([&] { Scene{s}; });
  EXPECT_EQ(opath, "ecm_view.enabled") << owhat;
}

TEST(Model, ToldCameraErrorMovesOnlyTheControllersCameraPose) {
  config::System s = config::LoadSystemConfig(kDefault);
  const Scene exact(s);
  EXPECT_TRUE(exact.X_RC_told.isApprox(exact.X_RC, 1e-15));
  auto* err = s.mutable_ecm()->mutable_told_camera_error();
  err->mutable_position()->set_x_m(0.002);
  err->mutable_rpy()->set_yaw_rad(0.01);
  const Scene told(s);
  EXPECT_TRUE(told.X_RC.isApprox(exact.X_RC, 1e-15));  // the true camera (what the sim renders) is unchanged
  EXPECT_TRUE(told.X_WC.isApprox(exact.X_WC, 1e-15));
  const Pose X_CCp = told.X_RC.inverse() * told.X_RC_told;
  EXPECT_NEAR((X_CCp.translation() - Vec3(0.002, 0, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR(Eigen::AngleAxisd(X_CCp.linear()).angle(), 0.01, 1e-12);
}

TEST(Model, HomeAsAPoseSolvesToTheSameJoints) {
  config::System s = config::LoadSystemConfig(kDefault);
  const Scene d(s);
  double position[3], quaternion[4];
  frames::ToPositionQuaternion(d.X_RT_home, position, quaternion);
  config::Pose* x_rt = s.mutable_home()->mutable_x_rt();
  x_rt->mutable_position()->set_x_m(position[0]);
  x_rt->mutable_position()->set_y_m(position[1]);
  x_rt->mutable_position()->set_z_m(position[2]);
  x_rt->mutable_quaternion()->set_x(quaternion[0]);
  x_rt->mutable_quaternion()->set_y(quaternion[1]);
  x_rt->mutable_quaternion()->set_z(quaternion[2]);
  x_rt->mutable_quaternion()->set_w(quaternion[3]);
  EXPECT_NO_THROW(config::ValidateSystemOrThrow(s, "test"));
  const Scene p(s);
  EXPECT_LT((p.q_home - d.q_home).cwiseAbs().maxCoeff(), 1e-5) << p.q_home.transpose();
}

}  // namespace
}  // namespace hfv::model
