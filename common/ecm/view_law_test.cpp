// Unit tests of ecm::EcmViewLaw, mostly in closed loop: the ECM classic chain with the default scene's camera mount
// X_KC, the default 640x480 pinhole camera, a quartet of world points (5 mm square) placed off the optical axis;
// each tick the points are projected through forward kinematics at q, the law steps, and the joints are assumed
// to reach q_cmd.
#include "ecm/view_law.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "kinematics/dvrk_models.hpp"
#include "testing/alloc_count.hpp"

namespace hfv::ecm {
namespace {

using frames::Pose;
using frames::Vec3;
using kinematics::ChainData;
using kinematics::ChainModel;

constexpr double kDt = kinematics::kDefaultTick_s;

// configs/default.pbtxt: ecm.x_kc (rotation rows [0 1 0; -1 0 0; 0 0 1]) and ecm.joint_positions.
Pose DefaultXKC() {
  Pose X = Pose::Identity();
  X.linear() << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  return X;
}
const Vec4 kQ0(0.0, -0.32, 0.04, 0.0);

ChainModel EcmModel() { return ChainModel(kinematics::EcmClassicParameters(DefaultXKC())); }

Pose CameraPose(const ChainModel& model, const Vec4& q) {
  ChainData data(model);
  EXPECT_EQ(kinematics::ForwardKinematics(model, q, data), kinematics::KinematicsStatus::kOk);
  return data.X_BT;  // X_EC
}

// A 5 mm square quartet in E's x-y plane (the skin's), centred on c_C, a point given in the camera frame at q.
std::vector<Vec3> Quartet(const ChainModel& model, const Vec4& q, const Vec3& c_C, double side_m = 0.005) {
  const Vec3 c_E = CameraPose(model, q) * c_C;
  const double h = 0.5 * side_m;
  return {c_E + Vec3(-h, -h, 0), c_E + Vec3(h, -h, 0), c_E + Vec3(h, h, 0), c_E + Vec3(-h, h, 0)};
}

struct View {
  std::vector<ImagePoint> points;
  double depth_m = 0.0;  // z in C of the quartet's centroid (the spot)
};

View Observe(const ChainModel& model, const camera::PinholeCamera& cam, const Vec4& q, const std::vector<Vec3>& p_E) {
  const Pose X_CE = CameraPose(model, q).inverse();
  View view;
  Vec3 centroid = Vec3::Zero();
  for (const Vec3& p : p_E) {
    const Vec3 p_C = X_CE * p;
    centroid += p_C / static_cast<double>(p_E.size());
    camera::Vec2 uv;
    ImagePoint ip;
    if (cam.Project(p_C, &uv) == camera::ProjectStatus::kOk && cam.InImage(uv)) {
      ip.u_px = uv.x();
      ip.v_px = uv.y();
      ip.valid = true;
    }
    view.points.push_back(ip);
  }
  view.depth_m = centroid.z();
  return view;
}

struct Box {
  double u0, u1, v0, v1;
};
Box BoxOf(const View& v) {
  Box b{1e9, -1e9, 1e9, -1e9};
  for (const ImagePoint& p : v.points) {
    if (!p.valid) continue;
    b.u0 = std::min(b.u0, p.u_px);
    b.u1 = std::max(b.u1, p.u_px);
    b.v0 = std::min(b.v0, p.v_px);
    b.v1 = std::max(b.v1, p.v_px);
  }
  return b;
}

// Largest distance of a box edge outside the central region [px] (0: inside).
double OutsideRegion(const Box& b, const EcmViewLawParams& p, const camera::Intrinsics& k) {
  const double u0 = -0.5 + p.region_u_min * k.width_px, u1 = -0.5 + p.region_u_max * k.width_px;
  const double v0 = -0.5 + p.region_v_min * k.height_px, v1 = -0.5 + p.region_v_max * k.height_px;
  return std::max({0.0, u0 - b.u0, b.u1 - u1, v0 - b.v0, b.v1 - v1});
}

bool Moving(EcmViewMode m) { return m == EcmViewMode::kTrack || m == EcmViewMode::kRecentre; }

struct Tick {
  Vec4 q;
  View view;
  EcmViewOutcome out;
};

// Closed loop for n ticks from q0; checks every tick's command against the limits, the caps and (away from the
// joint limits) the acceleration limit.
std::vector<Tick> RunLoop(EcmViewLaw& law, Vec4 q, const std::vector<Vec3>& p_E, int n, bool depth_known,
                          const std::function<bool(int)>& contact = [](int) { return false; }) {
  const ChainModel& model = law.model();
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  const EcmViewLawParams& p = law.params();
  std::vector<Tick> ticks;
  Vec4 qdot_prev = Vec4::Zero();
  for (int i = 0; i < n; ++i) {
    Tick t;
    t.q = q;
    t.view = Observe(model, cam, q, p_E);
    EcmViewInputs in;
    in.q = q;
    in.points = t.view.points.data();
    in.num_points = static_cast<int>(t.view.points.size());
    in.target_depth_known = depth_known;
    in.target_depth_m = t.view.depth_m;
    in.tool_in_contact = contact(i);
    in.dt_s = kDt;
    t.out = law.Step(in);
    EXPECT_TRUE(t.out.command_valid) << "tick " << i;
    EXPECT_TRUE(kinematics::WithinLimits(model, t.out.q_cmd)) << "tick " << i << ": " << t.out.q_cmd.transpose();
    for (int j = 0; j < kEcmJoints; ++j) {
      EXPECT_LE(std::abs(t.out.q_cmd(j) - q(j)), p.velocity_max(j) * kDt + 1e-12) << "tick " << i << " joint " << j;
      if (Moving(t.out.mode) && !t.out.limit_active) {  // a hold stops at once, by design
        EXPECT_LE(std::abs(t.out.qdot_cmd(j) - qdot_prev(j)), p.acceleration_max(j) * kDt + 1e-9)
            << "tick " << i << " joint " << j << " mode " << ToString(t.out.mode);
      }
    }
    EXPECT_EQ(t.out.q_cmd(kRoll), q(kRoll)) << "roll is held";
    qdot_prev = Moving(t.out.mode) ? t.out.qdot_cmd : Vec4::Zero();
    if (!Moving(t.out.mode)) {
      EXPECT_EQ(t.out.q_cmd, q) << "a hold commands q, tick " << i;
    }
    ticks.push_back(t);
    q = t.out.q_cmd;
  }
  return ticks;
}

// ---------------------------------------------------------------------------------------------------------------
// Convergence: the quartet off-centre (and away from the working distance) is brought into the central region and
// to the working distance, then the law holds still.

struct ConvergeCase {
  const char* name;
  Vec3 centre_C;  // quartet centre in the camera frame at the start [m]
  double working_distance_m;
  bool depth_known;
};

class Converge : public ::testing::TestWithParam<ConvergeCase> {};

constexpr int kConvergeTicks = 80;  // the bound asserted (2.6 s at 33 ms); measured 63-68

TEST_P(Converge, ReachesTheRegionAndTheWorkingDistance) {
  const ConvergeCase& c = GetParam();
  const ChainModel model = EcmModel();
  const camera::Intrinsics k = camera::DefaultIntrinsics();
  EcmViewLawParams p;
  p.working_distance_m = c.working_distance_m;
  EcmViewLaw law(model, k, p);
  const std::vector<Vec3> pts = Quartet(model, kQ0, c.centre_C);
  const std::vector<Tick> ticks = RunLoop(law, kQ0, pts, kConvergeTicks + 60, c.depth_known);

  ASSERT_EQ(ticks.front().out.mode, EcmViewMode::kTrack) << "the start must need tracking";
  ASSERT_GT(OutsideRegion(BoxOf(ticks.front().view), p, k), 50.0);
  int done = -1;
  for (int i = 1; i < static_cast<int>(ticks.size()); ++i) {
    if (ticks[i].out.mode == EcmViewMode::kHold) {
      done = i;
      break;
    }
    ASSERT_EQ(ticks[i].out.mode, EcmViewMode::kTrack) << "tick " << i;
  }
  ASSERT_GT(done, 0) << "never converged";
  EXPECT_LE(done, kConvergeTicks);
  const View& v = ticks[done].view;
  const Box b = BoxOf(v);
  EXPECT_EQ(OutsideRegion(b, p, k), 0.0);
  for (const ImagePoint& ip : v.points) EXPECT_TRUE(ip.valid);
  const double depth_error = v.depth_m - c.working_distance_m;
  if (c.depth_known) {
    EXPECT_LE(std::abs(depth_error), 0.5 * p.depth_deadband_m);
  } else {
    EXPECT_EQ(ticks[done].q(kInsertion), kQ0(kInsertion)) << "no depth: insertion held";
  }
  // Then still: every later tick holds at the same joints.
  for (size_t i = static_cast<size_t>(done); i < ticks.size(); ++i) {
    EXPECT_EQ(ticks[i].out.mode, EcmViewMode::kHold) << "tick " << i;
    EXPECT_EQ(ticks[i].q, ticks[done].q) << "tick " << i;
  }
  const double uc = 0.5 * (b.u0 + b.u1) - k.cx_px, vc = 0.5 * (b.v0 + b.v1) - k.cy_px;
  const Box b0 = BoxOf(ticks.front().view);
  const Vec4& qd = ticks[done].q;
  std::printf("[%s] start: box u %.1f..%.1f v %.1f..%.1f, depth %.4f m; converged after %d ticks: box u %.1f..%.1f "
              "v %.1f..%.1f (outside region %.2f px, law's error (%.2f, %.2f) px, box centre %.1f px from the image "
              "centre), depth error %.4f m; q (%.4f, %.4f, %.4f, %.4f)\n",
              c.name, b0.u0, b0.u1, b0.v0, b0.v1, ticks.front().view.depth_m, done, b.u0, b.u1, b.v0, b.v1,
              OutsideRegion(b, p, k), ticks[done].out.image_error_px.x(), ticks[done].out.image_error_px.y(),
              std::hypot(uc, vc), depth_error, qd(0), qd(1), qd(2), qd(3));
}

INSTANTIATE_TEST_SUITE_P(
    OffCentre, Converge,
    ::testing::Values(ConvergeCase{"right_3cm", Vec3(0.03, 0.0, 0.1), 0.1, true},
                      ConvergeCase{"down_2.5cm_closer", Vec3(0.0, 0.025, 0.1), 0.085, true},
                      ConvergeCase{"up_left_far", Vec3(-0.03, -0.02, 0.12), 0.09, true},
                      ConvergeCase{"right_no_depth", Vec3(0.03, 0.01, 0.1), 0.1, false}),
    [](const ::testing::TestParamInfo<ConvergeCase>& param_info) {
      std::string s = param_info.param.name;
      for (char& ch : s) {
        if (ch == '.') ch = '_';
      }
      return s;
    });

// Slow caps: the same start as right_3cm with caps a fifth of the default. The caps bind (some tick runs a joint
// at its cap), every tick stays within them (RunLoop), and the view still converges, later.
TEST(EcmViewLaw, SlowCapsBindAndStillConverge) {
  const ChainModel model = EcmModel();
  const camera::Intrinsics k = camera::DefaultIntrinsics();
  EcmViewLawParams p;
  p.velocity_max = Vec4(0.08, 0.08, 0.01, 0.08);
  EcmViewLaw law(model, k, p);
  const std::vector<Tick> ticks = RunLoop(law, kQ0, Quartet(model, kQ0, Vec3(0.03, 0.0, 0.1)), 200, true);
  int done = -1;
  double largest_ratio = 0.0;
  for (int i = 0; i < static_cast<int>(ticks.size()); ++i) {
    for (int j = 0; j < kEcmJoints; ++j) {
      largest_ratio = std::max(largest_ratio, std::abs(ticks[i].out.qdot_cmd(j)) / p.velocity_max(j));
    }
    if (i > 0 && done < 0 && ticks[i].out.mode == EcmViewMode::kHold) done = i;
  }
  EXPECT_NEAR(largest_ratio, 1.0, 1e-9) << "the caps never bound";
  ASSERT_GT(done, 0);
  EXPECT_LE(done, 150);
  EXPECT_EQ(OutsideRegion(BoxOf(ticks[done].view), p, k), 0.0);
  std::printf("slow caps (0.08 rad/s, 0.01 m/s): converged after %d ticks\n", done);
}

// Depth alone: the quartet on the axis but 3 cm too far: insertion closes the distance, yaw and pitch barely move.
TEST(EcmViewLaw, DepthAloneMovesTheInsertion) {
  const ChainModel model = EcmModel();
  EcmViewLawParams p;
  p.working_distance_m = 0.09;
  EcmViewLaw law(model, camera::DefaultIntrinsics(), p);
  const std::vector<Vec3> pts = Quartet(model, kQ0, Vec3(0.0, 0.0, 0.12));
  const std::vector<Tick> ticks = RunLoop(law, kQ0, pts, 120, true);
  int done = -1;
  for (int i = 1; i < static_cast<int>(ticks.size()); ++i) {
    if (ticks[i].out.mode == EcmViewMode::kHold) {
      done = i;
      break;
    }
  }
  ASSERT_GT(done, 0);
  EXPECT_LE(std::abs(ticks[done].view.depth_m - 0.09), 0.5 * p.depth_deadband_m);
  EXPECT_NEAR(ticks[done].q(kInsertion) - kQ0(kInsertion), 0.03, 0.004);
  EXPECT_LT(std::abs(ticks[done].q(kYaw) - kQ0(kYaw)), 0.01);
  EXPECT_LT(std::abs(ticks[done].q(kPitch) - kQ0(kPitch)), 0.01);
  std::printf("depth 0.12 -> %.4f m (working distance 0.09) after %d ticks, insertion +%.4f m\n",
              ticks[done].view.depth_m, done, ticks[done].q(kInsertion) - kQ0(kInsertion));
}

// ---------------------------------------------------------------------------------------------------------------
// Contact.

EcmViewInputs InputsFor(const Vec4& q, const View& v, bool contact) {
  EcmViewInputs in;
  in.q = q;
  in.points = v.points.data();
  in.num_points = static_cast<int>(v.points.size());
  in.target_depth_known = true;
  in.target_depth_m = v.depth_m;
  in.tool_in_contact = contact;
  in.dt_s = kDt;
  return in;
}

// In contact with every point well inside the image, the command is q exactly, wherever the points are (inside the
// region, or outside it where the same law out of contact would track).
TEST(EcmViewLaw, FrozenInContactCommandsQ) {
  const ChainModel model = EcmModel();
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  for (const Vec3& c : {Vec3(0.0, 0.0, 0.1), Vec3(0.03, 0.0, 0.1), Vec3(-0.02, 0.02, 0.13)}) {
    EcmViewLaw law(model, cam.intrinsics(), EcmViewLawParams{});
    const View v = Observe(model, cam, kQ0, Quartet(model, kQ0, c));
    const EcmViewOutcome out = law.Step(InputsFor(kQ0, v, true));
    EXPECT_EQ(out.mode, EcmViewMode::kFrozenInContact) << c.transpose();
    EXPECT_FALSE(out.near_border);
    EXPECT_EQ(out.q_cmd, kQ0);
    EXPECT_EQ(out.qdot_cmd, Vec4::Zero());
    if (c.x() != 0.0) {  // the control: without contact the same view is tracked
      EcmViewLaw free_law(model, cam.intrinsics(), EcmViewLawParams{});
      EXPECT_EQ(free_law.Step(InputsFor(kQ0, v, false)).mode, EcmViewMode::kTrack) << c.transpose();
    }
  }
  // Contact arriving mid-track stops the motion on that tick.
  EcmViewLaw law(model, cam.intrinsics(), EcmViewLawParams{});
  const std::vector<Vec3> pts = Quartet(model, kQ0, Vec3(0.03, 0.0, 0.1));
  const std::vector<Tick> ticks = RunLoop(law, kQ0, pts, 20, true, [](int i) { return i >= 10; });
  EXPECT_EQ(ticks[9].out.mode, EcmViewMode::kTrack);
  EXPECT_NE(ticks[9].out.q_cmd, ticks[9].q);
  for (int i = 10; i < 20; ++i) {
    EXPECT_EQ(ticks[i].out.mode, EcmViewMode::kFrozenInContact) << i;
    EXPECT_EQ(ticks[i].out.q_cmd, ticks[10].q) << i;
  }
}

// With nothing to centre on (centre_points false: the tool alone, no target seen yet) the points are only kept
// inside the image shrunk by border_margin_px + recentre_clearance_px: a quartet 3 cm off the axis, which the central
// region would pull in, is left where it is; one at the image's edge is brought in, to that inner border only.
TEST(EcmViewLaw, WithNothingToCentreOnKeepsThePointsInViewOnly) {
  const ChainModel model = EcmModel();
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  const EcmViewLawParams p;
  const View off = Observe(model, cam, kQ0, Quartet(model, kQ0, Vec3(0.03, 0.0, 0.1)));
  EcmViewInputs in = InputsFor(kQ0, off, false);
  in.centre_points = false;
  EcmViewLaw law(model, cam.intrinsics(), p);
  EXPECT_EQ(law.Step(in).mode, EcmViewMode::kHold);
  in.centre_points = true;
  EcmViewLaw centring(model, cam.intrinsics(), p);
  EXPECT_EQ(centring.Step(in).mode, EcmViewMode::kTrack);
  // Near the edge: tracked until inside the inner border, not to the central region.
  EcmViewLaw edge_law(model, cam.intrinsics(), p);
  Vec4 q = kQ0;
  const std::vector<Vec3> pts = Quartet(model, kQ0, Vec3(0.037, 0.0, 0.1));
  const double inner = p.border_margin_px + p.recentre_clearance_px;
  const double W = cam.intrinsics().width_px;
  EXPECT_GT(BoxOf(Observe(model, cam, q, pts)).u1, W - 0.5 - inner + p.deadband_px);
  bool moved = false;
  for (int i = 0; i < 120; ++i) {
    const View v = Observe(model, cam, q, pts);
    EcmViewInputs e = InputsFor(q, v, false);
    e.centre_points = false;
    const EcmViewOutcome out = edge_law.Step(e);
    moved = moved || out.mode == EcmViewMode::kTrack;
    q = out.q_cmd;
  }
  EXPECT_TRUE(moved);
  const Box b = BoxOf(Observe(model, cam, q, pts));
  EXPECT_LE(b.u1, W - 0.5 - inner + p.deadband_px);
  EXPECT_GT(OutsideRegion(b, p, cam.intrinsics()), 40.0) << "kept in view, not centred";
}

// In contact with a point inside the border margin, the law pivots just enough to clear it: the points end
// between border_margin_px + recentre_clearance_px / 2 and a little past border_margin_px + recentre_clearance_px
// from the edge (not centred), insertion untouched, then it freezes again.
TEST(EcmViewLaw, RecentresInContactOnlyAsMuchAsNeeded) {
  const ChainModel model = EcmModel();
  const camera::Intrinsics k = camera::DefaultIntrinsics();
  const EcmViewLawParams p;
  EcmViewLaw law(model, k, p);
  const std::vector<Vec3> pts = Quartet(model, kQ0, Vec3(0.034, 0.0, 0.1));
  const std::vector<Tick> ticks = RunLoop(law, kQ0, pts, 90, true, [](int) { return true; });
  ASSERT_TRUE(ticks.front().out.near_border) << ticks.front().out.min_border_distance_px;
  ASSERT_EQ(ticks.front().out.mode, EcmViewMode::kRecentre);
  EXPECT_NE(ticks.front().out.q_cmd, kQ0) << "it must move";
  int done = -1;
  for (int i = 1; i < static_cast<int>(ticks.size()); ++i) {
    if (ticks[i].out.mode == EcmViewMode::kFrozenInContact) {
      done = i;
      break;
    }
    ASSERT_EQ(ticks[i].out.mode, EcmViewMode::kRecentre) << i;
  }
  ASSERT_GT(done, 0);
  const double border = ticks[done].out.min_border_distance_px;
  EXPECT_GE(border, p.border_margin_px + 0.5 * p.recentre_clearance_px);
  EXPECT_LE(border, p.border_margin_px + p.recentre_clearance_px + 8.0);
  EXPECT_EQ(ticks[done].q(kInsertion), kQ0(kInsertion));
  for (size_t i = static_cast<size_t>(done); i < ticks.size(); ++i) {
    EXPECT_EQ(ticks[i].out.mode, EcmViewMode::kFrozenInContact) << i;
    EXPECT_EQ(ticks[i].q, ticks[done].q) << i;
  }
  std::printf("recentre in contact: border distance %.1f -> %.1f px in %d ticks (margin %.0f, clearance %.0f)\n",
              ticks.front().out.min_border_distance_px, border, done, p.border_margin_px, p.recentre_clearance_px);
}

// ---------------------------------------------------------------------------------------------------------------
// Joint limits: a view that needs the pitch 0.08 rad beyond its lower limit (from 0.06 rad inside it), with a
// small region and a low acceleration limit. The pitch brakes onto the limit within its acceleration limit, stays
// on it exactly, never turns back, and the law then holds (kBlocked): no creeping of the other joints.
TEST(EcmViewLaw, StopsAtAJointLimitWithoutOscillating) {
  const ChainModel model = EcmModel();
  const double lower = model.LowerLimits()[kPitch];
  Vec4 q_start = kQ0;
  q_start(kPitch) = lower + 0.06;
  Vec4 q_goal = q_start;
  q_goal(kPitch) = lower - 0.08;  // forward kinematics does not check limits
  q_goal(kYaw) = 0.05;
  // The quartet on the optical axis of the camera at q_goal, 0.1 m away.
  const Pose X_EC_goal = CameraPose(model, q_goal);
  const Vec3 c_C_start = CameraPose(model, q_start).inverse() * (X_EC_goal * Vec3(0, 0, 0.1));
  EcmViewLawParams p;  // a small region, so that the view cannot settle before the pitch runs out
  p.region_u_min = 0.4;
  p.region_u_max = 0.6;
  p.region_v_min = 0.4;
  p.region_v_max = 0.6;
  p.acceleration_max = Vec4(0.5, 0.5, 0.1, 0.5);  // slow enough to need braking before the limit
  EcmViewLaw law(model, camera::DefaultIntrinsics(), p);
  const std::vector<Tick> ticks = RunLoop(law, q_start, Quartet(model, q_start, c_C_start), 200, false);

  ASSERT_EQ(ticks.front().out.mode, EcmViewMode::kTrack);
  int reached = -1;
  int reversals = 0;
  double last_step = 0.0;
  for (int i = 0; i < static_cast<int>(ticks.size()); ++i) {
    const double step = ticks[i].out.q_cmd(kPitch) - ticks[i].q(kPitch);
    ASSERT_GE(ticks[i].out.q_cmd(kPitch), lower) << i;
    if (step * last_step < 0.0) ++reversals;
    if (step != 0.0) last_step = step;
    if (reached < 0 && ticks[i].out.q_cmd(kPitch) == lower) reached = i;
    if (reached >= 0) {
      EXPECT_EQ(ticks[i].out.q_cmd(kPitch), lower) << "left the limit at tick " << i;
    }
  }
  ASSERT_GE(reached, 0) << "the pitch never reached its limit";
  EXPECT_EQ(reversals, 0);
  // It brakes onto the limit: the pitch rate never changes by more than its acceleration limit per tick, the
  // arrival tick included (a law that ran into the limit and was clamped there would stop in one tick).
  const double a_dt = p.acceleration_max(kPitch) * kDt;
  double max_change = 0.0;
  for (size_t i = 1; i < ticks.size(); ++i) {
    const double change = std::abs(ticks[i].out.qdot_cmd(kPitch) - ticks[i - 1].out.qdot_cmd(kPitch));
    max_change = std::max(max_change, change);
  }
  EXPECT_LE(max_change, a_dt + 1e-9);
  // Settled: the view is out of reach, so the law ends blocked at the limit and commands q exactly, every tick
  // from some tick on (no creeping, no oscillation); the yaw never reversed on the way.
  int blocked = -1;
  for (int i = 0; i < static_cast<int>(ticks.size()); ++i) {
    if (blocked < 0 && ticks[i].out.mode == EcmViewMode::kBlocked) blocked = i;
  }
  ASSERT_GE(blocked, 0) << "never blocked: " << ToString(ticks.back().out.mode);
  int yaw_reversals = 0;
  double last_yaw = 0.0;
  double motion = 0.0;
  for (int i = 0; i < static_cast<int>(ticks.size()); ++i) {
    const double s = ticks[i].out.q_cmd(kYaw) - ticks[i].q(kYaw);
    if (s * last_yaw < 0.0) ++yaw_reversals;
    if (s != 0.0) last_yaw = s;
    if (i >= blocked) {
      EXPECT_EQ(ticks[i].out.mode, EcmViewMode::kBlocked) << i;
      EXPECT_TRUE(ticks[i].out.limit_active) << i;
      EXPECT_LT(ticks[i].out.achieved_fraction, EcmViewLawParams{}.blocked_fraction) << i;
      motion += (ticks[i].out.q_cmd - ticks[i].q).cwiseAbs().sum();
    }
  }
  EXPECT_EQ(motion, 0.0);
  EXPECT_EQ(yaw_reversals, 0);
  EXPECT_LE(blocked, 40);
  std::printf("pitch limit: reached after %d ticks, blocked from tick %d (achieved fraction %.3f), largest "
              "pitch-rate change %.4f rad/s per tick (a dt %.4f), image error left (%.1f, %.1f) px\n",
              reached, blocked, ticks.back().out.achieved_fraction, max_change, a_dt,
              ticks.back().out.image_error_px.x(), ticks.back().out.image_error_px.y());
}

// ---------------------------------------------------------------------------------------------------------------
// Holds and bad inputs.

TEST(EcmViewLaw, NothingValidHolds) {
  const ChainModel model = EcmModel();
  EcmViewLaw law(model, camera::DefaultIntrinsics(), EcmViewLawParams{});
  EcmViewInputs in;
  in.q = kQ0;
  EcmViewOutcome out = law.Step(in);  // no points at all
  EXPECT_EQ(out.mode, EcmViewMode::kHold);
  EXPECT_EQ(out.q_cmd, kQ0);
  // Points far off-centre but not valid, or not finite: ignored.
  const ImagePoint pts[3] = {{600.0, 20.0, false}, {std::nan(""), 100.0, true}, {630.0, 470.0, false}};
  in.points = pts;
  in.num_points = 3;
  out = law.Step(in);
  EXPECT_EQ(out.mode, EcmViewMode::kHold);
  EXPECT_EQ(out.num_valid_points, 0);
  EXPECT_EQ(out.q_cmd, kQ0);
}

TEST(EcmViewLaw, InvalidInputGivesNoNewMotion) {
  const ChainModel model = EcmModel();
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  EcmViewLaw law(model, cam.intrinsics(), EcmViewLawParams{});
  const View v = Observe(model, cam, kQ0, Quartet(model, kQ0, Vec3(0.03, 0.0, 0.1)));
  EcmViewInputs in = InputsFor(kQ0, v, false);
  in.q(1) = std::numeric_limits<double>::quiet_NaN();
  EcmViewOutcome out = law.Step(in);
  EXPECT_EQ(out.mode, EcmViewMode::kInvalidInput);
  EXPECT_FALSE(out.command_valid) << "nothing was commanded yet";

  in = InputsFor(kQ0, v, false);
  const EcmViewOutcome good = law.Step(in);
  ASSERT_EQ(good.mode, EcmViewMode::kTrack);
  for (double dt : {0.0, -0.033, 0.5, std::numeric_limits<double>::infinity()}) {
    in.dt_s = dt;
    out = law.Step(in);
    EXPECT_EQ(out.mode, EcmViewMode::kInvalidInput) << dt;
    EXPECT_TRUE(out.command_valid);
    EXPECT_EQ(out.q_cmd, good.q_cmd) << "the last command, " << dt;
  }
  in = InputsFor(kQ0, v, false);
  in.num_points = 4;
  in.points = nullptr;
  EXPECT_EQ(law.Step(in).mode, EcmViewMode::kInvalidInput);
}

TEST(EcmViewLaw, StepAllocatesNothing) {
  const ChainModel model = EcmModel();
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  EcmViewLaw law(model, cam.intrinsics(), EcmViewLawParams{});
  const std::vector<Vec3> pts = Quartet(model, kQ0, Vec3(0.03, 0.02, 0.11));
  std::vector<View> views;
  std::vector<Vec4> qs;
  Vec4 q = kQ0;
  for (int i = 0; i < 60; ++i) {  // record a loop first, then replay its inputs while counting
    views.push_back(Observe(model, cam, q, pts));
    qs.push_back(q);
    q = law.Step(InputsFor(q, views.back(), false)).q_cmd;
  }
  law.Reset();
  hfv::testing::StartCountingAllocations();
  for (int i = 0; i < 60; ++i) {
    const EcmViewOutcome out = law.Step(InputsFor(qs[i], views[i], i % 7 == 3));
    (void)out;
  }
  law.Reset();
  EXPECT_EQ(hfv::testing::StopCountingAllocations(), 0);
}

// ---------------------------------------------------------------------------------------------------------------
// Parameters.

void ExpectThrows(const EcmViewLawParams& p, const std::string& field) {
  const ChainModel model = EcmModel();
  try {
    EcmViewLaw law(model, camera::DefaultIntrinsics(), p);
    ADD_FAILURE() << "no throw for " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(EcmViewLawParams, BadParamsThrowNamingTheField) {
  EXPECT_NO_THROW(EcmViewLaw(EcmModel(), camera::DefaultIntrinsics(), EcmViewLawParams{}));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    std::function<void(EcmViewLawParams&)> change;
    const char* field;
  };
  const std::vector<Case> cases = {
      {[](EcmViewLawParams& p) { p.region_u_min = -0.1; }, "region_u_min"},
      {[](EcmViewLawParams& p) { p.region_u_max = 0.2; }, "region_u_max"},
      {[](EcmViewLawParams& p) { p.region_v_max = 1.5; }, "region_v_max"},
      {[](EcmViewLawParams& p) { p.region_v_min = 0.02; }, "region_v_min"},  // inside the border margin
      {[&](EcmViewLawParams& p) { p.working_distance_m = nan; }, "working_distance_m"},
      {[](EcmViewLawParams& p) { p.working_distance_m = 0.0; }, "working_distance_m"},
      {[](EcmViewLawParams& p) { p.deadband_px = -1.0; }, "deadband_px"},
      {[](EcmViewLawParams& p) { p.deadband_px = 130.0; }, "deadband_px"},
      {[](EcmViewLawParams& p) { p.depth_deadband_m = 0.0; }, "depth_deadband_m"},
      {[](EcmViewLawParams& p) { p.border_margin_px = 0.0; }, "border_margin_px"},
      {[](EcmViewLawParams& p) { p.recentre_clearance_px = -2.0; }, "recentre_clearance_px"},
      {[](EcmViewLawParams& p) { p.image_gain_per_s = 0.0; }, "image_gain_per_s"},
      {[](EcmViewLawParams& p) { p.depth_gain_per_s = 10.0; }, "depth_gain_per_s"},  // >= 1 / max_dt_s
      {[](EcmViewLawParams& p) { p.velocity_max(0) = 1.0; }, "velocity_max[0] (yaw)"},  // equal to the chain's
      {[](EcmViewLawParams& p) { p.velocity_max(2) = 0.25; }, "velocity_max[2] (insertion)"},
      {[](EcmViewLawParams& p) { p.velocity_max(3) = 0.0; }, "velocity_max[3] (roll)"},
      {[&](EcmViewLawParams& p) { p.acceleration_max(1) = nan; }, "acceleration_max[1] (pitch)"},
      {[](EcmViewLawParams& p) { p.singular_value_threshold = 0.0; }, "singular_value_threshold"},
      {[](EcmViewLawParams& p) { p.damping_max = -1.0; }, "damping_max"},
      {[](EcmViewLawParams& p) { p.max_dt_s = 0.0; }, "max_dt_s"},
      {[](EcmViewLawParams& p) { p.blocked_fraction = 1.0; }, "blocked_fraction"},
  };
  for (const Case& c : cases) {
    EcmViewLawParams p;
    c.change(p);
    ExpectThrows(p, c.field);
  }
}

TEST(EcmViewLawParams, WrongChainThrows) {
  const ChainModel psm(kinematics::PsmClassicLndParameters());
  EXPECT_THROW(EcmViewLaw(psm, camera::DefaultIntrinsics(), EcmViewLawParams{}), std::invalid_argument);
  camera::Intrinsics bad = camera::DefaultIntrinsics();
  bad.fx_px = 0.0;
  EXPECT_THROW(EcmViewLaw(EcmModel(), bad, EcmViewLawParams{}), std::invalid_argument);
}

}  // namespace
}  // namespace hfv::ecm
