#include "control/plate_roll.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "kinematics/dvrk_models.hpp"

namespace hfv::control {
namespace {

using frames::Vec3;

// A camera at p_R looking at target_R (OpenCV axes: z forward, y down as close to -z_R as it goes).
frames::Pose LookAt(const Vec3& p_R, const Vec3& target_R) {
  const Vec3 z = (target_R - p_R).normalized();
  Vec3 y = -Vec3::UnitZ() - (-Vec3::UnitZ()).dot(z) * z;
  y.normalize();
  frames::Pose X = frames::Pose::Identity();
  X.linear() << y.cross(z), y, z;
  X.translation() = p_R;
  return X;
}

class PlateRollTest : public ::testing::Test {
 protected:
  PlateRollTest() : psm_(kinematics::PsmClassicLndParameters()), camera_(camera::DefaultIntrinsics()), q_(6) {
    pattern_.corners_m = {Eigen::Vector2d(-0.0010, -0.0055), Eigen::Vector2d(-0.0050, -0.0030),
                          Eigen::Vector2d(-0.0025, 0.0055), Eigen::Vector2d(0.0055, 0.0080)};
    q_ << 0.0, 0.0, 0.12, 0.0, 0.0, 0.0;
    kinematics::ChainData chain(psm_);
    EXPECT_EQ(kinematics::ForwardKinematics(psm_, q_, chain), kinematics::KinematicsStatus::kOk);
    X_RT_ = chain.X_BT;  // the tool straight down the shaft, tip 0.124 m below the RCM
  }
  // The spot frame as the camera sees it, with the tool exactly on it (T = S).
  frames::Pose SpotInCamera(const frames::Pose& X_RC) const { return X_RC.inverse() * X_RT_; }
  // The camera on the far side of the plate's three near corners, 0.5 rad off the tool axis: the shaft stands
  // between it and them.
  frames::Pose FarSideCamera() const {
    const Vec3 tip = X_RT_.translation();
    const Vec3 x_T = X_RT_.linear().col(0);
    return LookAt(tip + 0.11 * (std::cos(0.5) * Vec3::UnitZ() + std::sin(0.5) * x_T), tip);
  }

  kinematics::ChainModel psm_;
  camera::PinholeCamera camera_;
  SpotPattern pattern_;
  Eigen::VectorXd q_;
  frames::Pose X_RT_;
  PlateRollParams params_;
};

TEST_F(PlateRollTest, ASphereWhoseLineOfSightCrossesTheShaftIsWhollyHidden) {
  // The camera 0.1 m from plate sphere 3 on the line through that sphere and the shaft's axis 25 mm above the
  // tip: the sphere is behind the shaft's middle. Looking the other way along the same line (from below the
  // skin), the shaft is behind the sphere and does not cover it.
  const Vec3 tip = X_RT_.translation();
  const Vec3 z_T = X_RT_.linear().col(2);
  const Vec3 s3 = X_RT_ * Vec3(pattern_.corners_m[3].x(), pattern_.corners_m[3].y(), -pattern_.told_marker_height_m);
  const Vec3 dir = (tip - 0.025 * z_T - s3).normalized();
  const frames::Pose X_RC = LookAt(s3 + 0.1 * dir, tip);
  const PlateView v = PlateGapPx(camera_, X_RC, pattern_, psm_, q_, X_RT_, params_);
  EXPECT_LE(v.gap_px[3], -2.0 * v.radius_px[3]);
  const double z = (X_RC.inverse() * s3).z();
  EXPECT_NEAR(v.radius_px[3], camera_.intrinsics().fx_px * pattern_.sphere_radius_m / z, 0.05);
  const PlateView w = PlateGapPx(camera_, LookAt(s3 - 0.1 * dir, tip), pattern_, psm_, q_, X_RT_, params_);
  EXPECT_GT(w.gap_px[3], 0.0);
}

TEST_F(PlateRollTest, KeepsTheSpotsOwnRollWhenItIsClear) {
  // The camera beside the tool, on the side of the plate's three near corners, 18 degrees off the axis.
  const Vec3 tip = X_RT_.translation();
  const Vec3 x_T = X_RT_.linear().col(0);
  const frames::Pose X_RC = LookAt(tip + 0.11 * (std::cos(0.31) * Vec3::UnitZ() - std::sin(0.31) * x_T), tip);
  const PlateRollChoice c = ChoosePlateRoll(camera_, X_RC, SpotInCamera(X_RC), pattern_, psm_, q_, params_);
  ASSERT_TRUE(c.ok);
  EXPECT_EQ(c.roll_rad, 0.0);
  EXPECT_EQ(c.clear_spheres, 4);
  EXPECT_EQ(c.gap_px, c.gap_at_zero_px);
  EXPECT_GE(c.gap_px, params_.clear_px);
}

TEST_F(PlateRollTest, TurnsThePlateWhenTheShaftHidesASphere) {
  const frames::Pose X_RC = FarSideCamera();
  const frames::Pose X_CS = SpotInCamera(X_RC);
  const PlateRollChoice c = ChoosePlateRoll(camera_, X_RC, X_CS, pattern_, psm_, q_, params_);
  ASSERT_TRUE(c.ok);
  EXPECT_LT(c.gap_at_zero_px, params_.clear_px);
  EXPECT_NE(c.roll_rad, 0.0);
  EXPECT_EQ(c.clear_spheres, 4);
  // The chosen roll is clear, and no candidate nearer the spot's own roll is.
  const PlateView chosen = PlateGapPx(camera_, X_RC, pattern_, psm_, q_, X_RC * RollAboutZ(X_CS, c.roll_rad), params_);
  for (double g : chosen.gap_px) EXPECT_GE(g, params_.clear_px);
  const double step = 2.0 * M_PI / params_.candidates;
  for (double roll = -std::abs(c.roll_rad) + step / 2; roll < std::abs(c.roll_rad) - step / 2; roll += step / 2) {
    const double r = std::round(roll / step) * step;
    if (std::abs(r) >= std::abs(c.roll_rad) - 1e-9) continue;
    const PlateView v = PlateGapPx(camera_, X_RC, pattern_, psm_, q_, X_RC * RollAboutZ(X_CS, r), params_);
    EXPECT_LT(*std::min_element(v.gap_px.begin(), v.gap_px.end()), params_.clear_px) << "roll " << r;
  }
}

TEST_F(PlateRollTest, ARetryAvoidsTheRollThatFailed) {
  const frames::Pose X_RC = FarSideCamera();
  const frames::Pose X_CS = SpotInCamera(X_RC);
  const PlateRollChoice first = ChoosePlateRoll(camera_, X_RC, X_CS, pattern_, psm_, q_, params_);
  ASSERT_TRUE(first.ok);
  PlateRollParams retry = params_;
  retry.avoid_rad = first.roll_rad;
  const PlateRollChoice second = ChoosePlateRoll(camera_, X_RC, X_CS, pattern_, psm_, q_, retry);
  ASSERT_TRUE(second.ok);
  EXPECT_GE(std::abs(std::remainder(second.roll_rad - first.roll_rad, 2.0 * M_PI)), retry.avoid_within_rad)
      << first.roll_rad << " then " << second.roll_rad;
  // Avoiding the spot frame's own roll works too (a clear view at roll 0 is then not kept).
  retry.avoid_rad = 0.0;
  const PlateRollChoice third = ChoosePlateRoll(camera_, X_RC, X_CS, pattern_, psm_, q_, retry);
  ASSERT_TRUE(third.ok);
  EXPECT_GE(std::abs(third.roll_rad), retry.avoid_within_rad);
}

TEST_F(PlateRollTest, LooksAsideAcrossTheViewTowardTheImageCentre) {
  // The camera off to the tool's -x side and a little to its +y side: stepping across the view moves the tip
  // perpendicular to both the tool axis and the line of sight, first toward the image centre.
  const Vec3 tip = X_RT_.translation();
  const frames::Pose X_RC = LookAt(tip + Vec3(-0.03, 0.01, 0.1), tip + Vec3(0.0, 0.004, 0.0));
  const frames::Pose a = LookAsidePose(camera_, X_RC, X_RT_, 0.015, false);
  const frames::Pose b = LookAsidePose(camera_, X_RC, X_RT_, 0.015, true);
  const Vec3 step = a.translation() - tip;
  EXPECT_NEAR(step.norm(), 0.015, 1e-12);
  EXPECT_NEAR(step.dot(X_RT_.linear().col(2)), 0.0, 1e-12);
  EXPECT_NEAR(step.dot(tip - X_RC.translation()), 0.0, 1e-12);
  EXPECT_NEAR((b.translation() - tip + step).norm(), 0.0, 1e-12);  // the other side
  EXPECT_TRUE(a.linear().isApprox(X_RT_.linear()));
  auto off_centre = [&](const frames::Pose& X) {
    camera::Vec2 uv;
    EXPECT_EQ(camera_.ProjectCentred(X_RC.inverse() * X.translation(), &uv), camera::ProjectStatus::kOk);
    return uv.norm();
  };
  EXPECT_LT(off_centre(a), off_centre(b));
}

TEST(RollAboutZ, TurnsAboutTheFramesOwnZ) {
  const frames::Pose X = frames::FromPositionRpy(Vec3(0.01, 0.02, 0.03), Vec3(0.2, -0.4, 0.9));
  const frames::Pose Y = RollAboutZ(X, 0.7);
  EXPECT_NEAR((Y.linear().col(2) - X.linear().col(2)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((Y.translation() - X.translation()).norm(), 0.0, 0.0);
  EXPECT_NEAR(std::acos(Y.linear().col(0).dot(X.linear().col(0))), 0.7, 1e-9);
  EXPECT_GT(X.linear().col(0).cross(Y.linear().col(0)).dot(X.linear().col(2)), 0.0);  // counter-clockwise about z
}

}  // namespace
}  // namespace hfv::control
