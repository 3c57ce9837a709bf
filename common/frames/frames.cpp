#include "frames/frames.hpp"

#include <algorithm>
#include <cmath>

namespace hfv::frames {

Mat3 Skew(const Vec3& w) {
  Mat3 S;
  S << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return S;
}

Mat3 ExpSO3(const Vec3& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  double a;  // sin(t)/t
  double b;  // (1-cos(t))/t^2
  if (theta < 1e-5) {
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  const Mat3 W = Skew(w);
  return Mat3::Identity() + a * W + b * W * W;
}

Vec3 LogSO3(const Mat3& R) {
  const double cos_theta = std::clamp((R.trace() - 1.0) * 0.5, -1.0, 1.0);
  const double theta = std::acos(cos_theta);
  const Vec3 vee(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  if (theta < 1e-5) {
    return 0.5 * (1.0 + theta * theta / 6.0) * vee;
  }
  if (M_PI - theta < 1e-4) {
    // Near pi the antisymmetric part vanishes: take the axis from the symmetric part,
    // (R + R^T) / 2 = cos(t) I + (1 - cos(t)) a a^T.
    const Mat3 A = (0.5 * (R + R.transpose()) - cos_theta * Mat3::Identity()) / (1.0 - cos_theta);
    int k = 0;
    A.diagonal().maxCoeff(&k);
    Vec3 axis = A.col(k).normalized();
    // The sign of the axis comes from the (small) antisymmetric part, 2 sin(t) a.
    if (axis.dot(vee) < 0.0) axis = -axis;
    return theta * axis;
  }
  return theta / (2.0 * std::sin(theta)) * vee;
}

namespace {
// Left Jacobian of SO(3): V in exp((v, w)) = (ExpSO3(w), V v).
Mat3 LeftJacobianSO3(const Vec3& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  double b;  // (1-cos t)/t^2
  double c;  // (t - sin t)/t^3
  if (theta < 1e-4) {
    b = 0.5 - theta2 / 24.0;
    c = 1.0 / 6.0 - theta2 / 120.0;
  } else {
    b = (1.0 - std::cos(theta)) / theta2;
    c = (theta - std::sin(theta)) / (theta2 * theta);
  }
  const Mat3 W = Skew(w);
  return Mat3::Identity() + b * W + c * W * W;
}
}  // namespace

Pose ExpSE3(const Vec6& xi) {
  const Vec3 v = xi.head<3>();
  const Vec3 w = xi.tail<3>();
  Pose X = Pose::Identity();
  X.linear() = ExpSO3(w);
  X.translation() = LeftJacobianSO3(w) * v;
  return X;
}

Vec6 LogSE3(const Pose& X) {
  const Vec3 w = LogSO3(X.linear());
  Vec6 xi;
  xi.tail<3>() = w;
  xi.head<3>() = LeftJacobianSO3(w).inverse() * X.translation();
  return xi;
}

Mat6 Adjoint(const Pose& X_AB) {
  const Mat3& R = X_AB.linear();
  Mat6 Ad = Mat6::Zero();
  Ad.topLeftCorner<3, 3>() = R;
  Ad.topRightCorner<3, 3>() = Skew(X_AB.translation()) * R;
  Ad.bottomRightCorner<3, 3>() = R;
  return Ad;
}

Vec6 PoseErrorInBase(const Pose& current, const Pose& target) {
  Vec6 e;
  e.head<3>() = target.translation() - current.translation();
  e.tail<3>() = LogSO3(target.linear() * current.linear().transpose());
  return e;
}

Pose FromPositionQuaternion(const double position_m[3], const double orientation_xyzw[4]) {
  Eigen::Quaterniond q(orientation_xyzw[3], orientation_xyzw[0], orientation_xyzw[1], orientation_xyzw[2]);
  q.normalize();
  Pose X = Pose::Identity();
  X.linear() = q.toRotationMatrix();
  X.translation() = Vec3(position_m[0], position_m[1], position_m[2]);
  return X;
}

void ToPositionQuaternion(const Pose& X, double position_m[3], double orientation_xyzw[4]) {
  Eigen::Quaterniond q(X.linear());
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  for (int i = 0; i < 3; ++i) position_m[i] = X.translation()[i];
  orientation_xyzw[0] = q.x();
  orientation_xyzw[1] = q.y();
  orientation_xyzw[2] = q.z();
  orientation_xyzw[3] = q.w();
}

Pose FromPositionRpy(const Vec3& position_m, const Vec3& rpy_rad) {
  Pose X = Pose::Identity();
  X.linear() = (Eigen::AngleAxisd(rpy_rad.z(), Vec3::UnitZ()) * Eigen::AngleAxisd(rpy_rad.y(), Vec3::UnitY()) *
                Eigen::AngleAxisd(rpy_rad.x(), Vec3::UnitX()))
                   .toRotationMatrix();
  X.translation() = position_m;
  return X;
}

bool IsValidPose(const Pose& X, double tol) {
  if (!X.matrix().allFinite()) return false;
  const Mat3& R = X.linear();
  return (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff() < tol && std::abs(R.determinant() - 1.0) < tol;
}

}  // namespace hfv::frames
