// SE(3) helpers: poses as Eigen isometries, twists, exponential / logarithm, adjoints, pose errors.
//
// Conventions (used by every hfv library):
// - X_AB is the pose of frame B in frame A: p_A = X_AB * p_B.
// - A twist is a 6-vector (v, w): v [m or m/s] the velocity of the point at the frame's origin,
//   w [rad or rad/s] the angular velocity, both in the frame's axes.
// - All functions are real-time safe (no allocation, no throw).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace hfv::frames {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Pose = Eigen::Isometry3d;

/// [w]x: the cross-product matrix, Skew(a) * b == a.cross(b).
Mat3 Skew(const Vec3& w);

/// Rodrigues: rotation by |w| rad about w / |w|. Exact for small |w| (Taylor terms).
Mat3 ExpSO3(const Vec3& w);

/// Inverse of ExpSO3, |result| in [0, pi]. Well defined near 0 and near pi.
Vec3 LogSO3(const Mat3& R);

/// Exponential of a body twist (v, w): the pose reached after moving with the constant twist for unit time.
/// A pure rotation (v = 0) rotates about the frame's origin and leaves it in place.
Pose ExpSE3(const Vec6& xi);

/// Inverse of ExpSE3.
Vec6 LogSE3(const Pose& X);

/// Adjoint of X_AB: maps a twist expressed at B's origin in B's axes to the same rigid motion expressed at
/// A's origin in A's axes: xi_A = Adjoint(X_AB) * xi_B. With (v, w) ordering:
/// [R, [p]x R; 0, R].
Mat6 Adjoint(const Pose& X_AB);

/// Pose error from `current` to `target`, both in the same base frame: (p_target - p_current,
/// log(R_target R_current^T)), i.e. position error and axis-angle rotation error in base axes.
Vec6 PoseErrorInBase(const Pose& current, const Pose& target);

/// Pose from a position [m] and a unit quaternion (x, y, z, w). The quaternion is normalised.
Pose FromPositionQuaternion(const double position_m[3], const double orientation_xyzw[4]);

/// Position [m] and unit quaternion (x, y, z, w) of a pose (w >= 0).
void ToPositionQuaternion(const Pose& X, double position_m[3], double orientation_xyzw[4]);

/// Pose from a position [m] and roll-pitch-yaw angles [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)).
Pose FromPositionRpy(const Vec3& position_m, const Vec3& rpy_rad);

/// True when every entry of the pose's matrix is finite and its rotation is orthonormal within tol.
bool IsValidPose(const Pose& X, double tol = 1e-6);

}  // namespace hfv::frames
