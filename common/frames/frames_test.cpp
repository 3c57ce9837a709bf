#include "frames/frames.hpp"

#include <gtest/gtest.h>

#include <random>

namespace hfv::frames {
namespace {

Vec6 RandomTwist(std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  Vec6 xi;
  for (int i = 0; i < 6; ++i) xi[i] = u(rng);
  return xi;
}

TEST(Frames, ExpLogRoundTrip) {
  std::mt19937 rng(1);
  for (int k = 0; k < 1000; ++k) {
    const Vec6 xi = RandomTwist(rng, 1.5);
    const Vec6 back = LogSE3(ExpSE3(xi));
    EXPECT_LT((back - xi).norm(), 1e-9) << xi.transpose();
  }
}

TEST(Frames, LogSO3NearPi) {
  const Vec3 w = Vec3(0.3, -0.5, 0.8).normalized() * (M_PI - 1e-6);
  const Vec3 back = LogSO3(ExpSO3(w));
  EXPECT_LT((ExpSO3(back) - ExpSO3(w)).norm(), 1e-8);
}

TEST(Frames, PureRotationKeepsOrigin) {
  Vec6 xi = Vec6::Zero();
  xi.tail<3>() = Vec3(0.2, -0.4, 0.7);
  const Pose X = ExpSE3(xi);
  EXPECT_LT(X.translation().norm(), 1e-15);
}

// The adjoint maps a body twist in B to the same motion seen from A: exp in A equals conjugated exp in B.
TEST(Frames, AdjointMatchesConjugation) {
  std::mt19937 rng(2);
  for (int k = 0; k < 200; ++k) {
    const Pose X_AB = ExpSE3(RandomTwist(rng, 1.0));
    const Vec6 xi_B = RandomTwist(rng, 0.5);
    const Pose lhs = ExpSE3(Adjoint(X_AB) * xi_B);
    const Pose rhs = X_AB * ExpSE3(xi_B) * X_AB.inverse();
    EXPECT_LT((lhs.matrix() - rhs.matrix()).norm(), 1e-9);
  }
}

TEST(Frames, PoseErrorIsZeroAtTargetAndRecoversRotation) {
  std::mt19937 rng(3);
  const Pose X = ExpSE3(RandomTwist(rng, 1.0));
  EXPECT_LT(PoseErrorInBase(X, X).norm(), 1e-12);
  const Vec3 w(0.01, -0.02, 0.03);
  Pose Y = X;
  Y.linear() = ExpSO3(w) * X.linear();
  Y.translation() += Vec3(1e-3, 2e-3, -3e-3);
  const Vec6 e = PoseErrorInBase(X, Y);
  EXPECT_LT((e.tail<3>() - w).norm(), 1e-12);
  EXPECT_LT((e.head<3>() - Vec3(1e-3, 2e-3, -3e-3)).norm(), 1e-15);
}

TEST(Frames, QuaternionRoundTrip) {
  std::mt19937 rng(4);
  const Pose X = ExpSE3(RandomTwist(rng, 2.0));
  double p[3], q[4];
  ToPositionQuaternion(X, p, q);
  const Pose Y = FromPositionQuaternion(p, q);
  EXPECT_LT((X.matrix() - Y.matrix()).norm(), 1e-12);
  EXPECT_TRUE(IsValidPose(Y));
  Pose bad = Y;
  bad.matrix()(0, 3) = std::nan("");
  EXPECT_FALSE(IsValidPose(bad));
}

}  // namespace
}  // namespace hfv::frames
