#include "control/spot_frame.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace hfv::control {
namespace {

using frames::Vec3;

double AngleBetween(const Vec3& a, const Vec3& b) { return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)); }

TEST(TiltOnto, TurnsZOntoTheTargetByTheSmallestRotationAboutTheOrigin) {
  frames::Pose X = frames::FromPositionRpy(Vec3(0.01, -0.02, 0.1), Vec3(0.3, -0.2, 1.1));
  const Vec3 z_new = Vec3(0.2, -0.1, 1.0).normalized();
  const frames::Pose Y = TiltOnto(X, z_new);
  EXPECT_NEAR((Y.linear().col(2) - z_new).norm(), 0.0, 1e-12);
  EXPECT_NEAR((Y.translation() - X.translation()).norm(), 0.0, 1e-15);
  EXPECT_NEAR((Y.linear() * Y.linear().transpose() - frames::Mat3::Identity()).norm(), 0.0, 1e-12);
  // The rotation from X to Y turns by exactly the angle between the two z axes (no twist about them).
  const Vec3 w = frames::LogSO3(Y.linear() * X.linear().transpose());
  EXPECT_NEAR(w.norm(), AngleBetween(X.linear().col(2), z_new), 1e-12);
  EXPECT_NEAR(w.dot(z_new), 0.0, 1e-12);
}

TEST(SpotOnTouchPlane, SlidesTheCentreAlongTheLineOfSightOntoThePlaneOfTheTouch) {
  const Vec3 camera(0.0, -0.04, 0.11);
  const Vec3 truth(0.002, 0.001, 0.0);                  // the spot centre on a plane tilted 20 degrees
  const Vec3 n = Vec3(0.0, std::sin(0.35), std::cos(0.35));
  const Vec3 estimate = camera + 1.02 * (truth - camera);  // seen in the right direction, 2 % too deep
  const Vec3 touch = truth + 0.0008 * n.cross(Vec3::UnitX()).normalized();  // a touch 0.8 mm aside, on the plane
  const Vec3 moved = SpotOnTouchPlane(camera, estimate, n, touch, 0.005);
  EXPECT_NEAR((moved - truth).norm(), 0.0, 1e-12);
  EXPECT_NEAR((moved - camera).normalized().dot((estimate - camera).normalized()), 1.0, 1e-12);
  // Too far a move, or a line of sight along the plane: unchanged.
  EXPECT_EQ(SpotOnTouchPlane(camera, estimate, n, touch + 0.01 * n, 0.005), estimate);
  const Vec3 grazing = camera + Vec3(0.0, 0.1, 0.0);
  EXPECT_EQ(SpotOnTouchPlane(camera, grazing, Vec3::UnitZ(), touch, 0.005), grazing);
}

SpotPattern TestPattern() {
  SpotPattern p;
  p.corners_m = {Eigen::Vector2d(-0.0065, -0.0055), Eigen::Vector2d(0.0075, -0.006), Eigen::Vector2d(0.006, 0.007),
                 Eigen::Vector2d(-0.0055, 0.0062)};
  return p;
}

camera::Intrinsics TestIntrinsics() {
  camera::Intrinsics k;
  k.width_px = 1280;
  k.height_px = 1024;
  k.fx_px = k.fy_px = 1100.0;
  k.cx_px = 640.0;
  k.cy_px = 512.0;
  return k;
}

// The images of a spot frame's quartet fix its position once the normal is given: a frame with a wrong tilt and
// the depth that goes with it is refitted, with the true normal, back onto the true frame; with its own normal the
// refit leaves it where it is.
TEST(RefitToNormal, TheTrueNormalGivesTheTrueDepth) {
  const camera::PinholeCamera camera(TestIntrinsics());
  const SpotPattern pattern = TestPattern();
  const frames::Pose truth = frames::FromPositionRpy(Vec3(0.004, -0.003, 0.105), Vec3(0.5, -0.3, 0.4));
  // The true quartet's sphere images, and a pose that fits them with a 3 degree tilt error (the fit's trade).
  std::array<Eigen::Vector2d, 4> images;
  for (int i = 0; i < 4; ++i) {
    const auto& c = pattern.corners_m[static_cast<size_t>(i)];
    ASSERT_EQ(camera.Project(truth * Vec3(c.x(), c.y(), -0.0008), &images[static_cast<size_t>(i)]),
              camera::ProjectStatus::kOk);
  }
  const Vec3 z_wrong = frames::ExpSO3(Vec3(0.05, 0.02, 0.0)) * truth.linear().col(2);
  frames::Pose tilted;
  ASSERT_TRUE(RefitToNormal(camera, truth, z_wrong, pattern, 0.0008, images, &tilted));
  EXPECT_GT((tilted.translation() - truth.translation()).norm(), 5e-4);  // the tilt costs depth
  frames::Pose back;
  ASSERT_TRUE(RefitToNormal(camera, tilted, truth.linear().col(2), pattern, 0.0008, images, &back));
  EXPECT_NEAR((back.translation() - truth.translation()).norm(), 0.0, 1e-7);
  EXPECT_NEAR(AngleBetween(back.linear().col(2), truth.linear().col(2)), 0.0, 1e-9);
  frames::Pose same;
  ASSERT_TRUE(RefitToNormal(camera, tilted, tilted.linear().col(2), pattern, 0.0008, &same));
  EXPECT_NEAR((same.translation() - tilted.translation()).norm(), 0.0, 1e-8);
  EXPECT_FALSE(RefitToNormal(camera, truth, Vec3(NAN, 0.0, 1.0), pattern, 0.0008, &same));
}

TEST(TurnToward, TurnsByAtMostTheLimitInTheirCommonPlane) {
  const Vec3 a = Vec3(0.0, 0.0, 1.0), b = Vec3(0.0, std::sin(0.3), std::cos(0.3));
  const Vec3 c = TurnToward(a, 2.0 * b, 0.1);
  EXPECT_NEAR(AngleBetween(a, c), 0.1, 1e-12);
  EXPECT_NEAR(AngleBetween(c, b), 0.2, 1e-12);
  EXPECT_NEAR(c.norm(), 1.0, 1e-12);
  EXPECT_NEAR((TurnToward(a, b, 0.5) - b).norm(), 0.0, 1e-12);  // within the limit: all the way
}

TEST(PlateOnSpot, ProjectsThePlateAtTheToldHeightAboveTheSpot) {
  const camera::PinholeCamera cam(camera::DefaultIntrinsics());
  SpotPattern p;
  p.corners_m = {Eigen::Vector2d(0.006, 0.001), Eigen::Vector2d(-0.002, 0.005), Eigen::Vector2d(-0.005, -0.003),
                 Eigen::Vector2d(0.003, -0.006)};
  // A spot 0.12 m in front of the camera, its z (into the skin) along the optical axis: the plate is nearer.
  frames::Pose X_CS = frames::Pose::Identity();
  X_CS.translation() = Vec3(0.0, 0.0, 0.12);
  camera::Features s;
  camera::Depths Z;
  ASSERT_TRUE(PlateOnSpot(cam, X_CS, p, &s, &Z));
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(Z(i), 0.12 - p.told_marker_height_m, 1e-15);
  // Centred pixels of a sphere on the optical axis plane: about f x / z (the ellipse centre is a little further).
  const double f = camera::DefaultIntrinsics().fx_px;
  EXPECT_NEAR(s(0), f * 0.006 / 0.114, 0.05);
  X_CS.translation() = Vec3(0.0, 0.0, -0.1);  // behind the camera
  EXPECT_FALSE(PlateOnSpot(cam, X_CS, p, &s, &Z));
}

TEST(NormalRefiner, FollowsTheCameraUntilContactThenAveragesTheForceDirection) {
  NormalRefiner r(NormalRefinerParams{});
  const Vec3 cam = Vec3(0.05, 0.0, -1.0).normalized();
  const Vec3 truth = Vec3(0.0, 0.03, -1.0).normalized();
  EXPECT_NEAR((r.Update(cam, 0.5 * truth, /*contact=*/false, Vec3::Zero()) - cam).norm(), 0.0, 1e-15);
  EXPECT_FALSE(r.refined());
  EXPECT_NEAR((r.Update(cam, 0.1 * truth, true, Vec3::Zero()) - cam).norm(), 0.0, 1e-15) << "below min_force_n: not used";
  // Sliding ticks (the tip moved 0.1 mm across the normal) do not count: friction tilts the force.
  r.Update(cam, 0.5 * Vec3(0.3, 0.0, -1.0).normalized(), true, Vec3(1e-4, 0.0, 0.0));
  EXPECT_FALSE(r.refined());
  for (int i = 0; i < 200; ++i) r.Update(cam, 0.5 * truth, true, Vec3::Zero());
  EXPECT_TRUE(r.refined());
  EXPECT_LT(AngleBetween(r.normal_R(), truth), 1e-4);
  // Out of contact (a retry), the refined normal stays; a new spot forgets it.
  EXPECT_LT(AngleBetween(r.Update(cam, Vec3::Zero(), false, Vec3::Zero()), truth), 1e-4);
  r.Reset();
  EXPECT_NEAR((r.Update(cam, Vec3::Zero(), false, Vec3::Zero()) - cam).norm(), 0.0, 1e-15);
}

TEST(NormalRefiner, IgnoresForcesFarFromTheCamerasNormalAndNonFiniteInput) {
  NormalRefiner r(NormalRefinerParams{});
  const Vec3 cam = -Vec3::UnitZ();
  r.Update(cam, Vec3(1.0, 0.0, -0.2), true, Vec3::Zero());  // 79 degrees off: a snag, not the normal
  EXPECT_FALSE(r.refined());
  r.Update(cam, Vec3(NAN, 0.0, -1.0), true, Vec3::Zero());
  EXPECT_FALSE(r.refined());
  EXPECT_TRUE(r.normal_R().allFinite());
  EXPECT_THROW(NormalRefiner(NormalRefinerParams{0.0, 0.25, 0.35, 2e-5}), std::invalid_argument);
}

}  // namespace
}  // namespace hfv::control
