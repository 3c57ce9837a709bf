// Pinhole camera model, point projection, the interaction matrix of image points, and the analytic image
// of a sphere.
//
// Frames and conventions:
// - Camera frame C: OpenCV optical convention, z forward (along the optical axis), x right, y down [m].
// - Absolute pixels: (u, v) with u = fx x / z + cx, v = fy y / z + cy; the top-left pixel's centre is (0, 0).
// - Centred pixels (the feature convention of hfv): (u - cx, v - cy), i.e. relative to the principal point.
// - A feature vector stacks the 4 landmarks' centred pixels: (u0, v0, u1, v1, u2, v2, u3, v3) [px].
// - A camera twist (v, w) is the velocity of the camera's origin [m/s] and its angular velocity [rad/s], both in
//   camera axes. For a static point the point moves in the camera frame as dp/dt = -v - w x p, and its centred
//   pixels move as d(u, v)/dt = L * (v, w), with L the interaction matrix below.
//
// Real-time safety: the constructor validates and may throw std::invalid_argument; every other function uses
// fixed-size Eigen types, allocates nothing, never throws, and returns a status.
#pragma once

#include <Eigen/Core>

#include "camera/pseudo_inverse.hpp"
#include "frames/frames.hpp"

namespace hfv::camera {

using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;
using Mat26 = Eigen::Matrix<double, 2, 6>;
using Features = Eigen::Matrix<double, 8, 1>;  // 4 points, centred px
using Depths = Eigen::Vector4d;                // depth z of each point in C [m]
// Mat86 (stacked interaction matrix, [px/m | px/rad]) and Mat68 come from camera/pseudo_inverse.hpp.

constexpr int kNumPoints = 4;

/// Pinhole intrinsics (no distortion). Plain struct so that a config loader can fill it; defaults in
/// DefaultIntrinsics().
struct Intrinsics {
  int width_px = 0;
  int height_px = 0;
  double fx_px = 0.0;  // focal length along x [px]
  double fy_px = 0.0;  // focal length along y [px]
  double cx_px = 0.0;  // principal point [px, absolute]
  double cy_px = 0.0;
};

/// The endoscope of docs/METHOD.md §Facts: the dVRK Classic's 640x480 monocular image; f = 800 px (the value of the
/// report's scene, a ~44 deg horizontal field of view, which shows a 12 mm quartet at 0.1 m as ~100 px); principal
/// point at the image centre (an ideal, simulated camera has no offset).
Intrinsics DefaultIntrinsics();

/// Throws std::invalid_argument naming the field, its value and what was expected, if `k` is not a valid
/// pinhole model (positive size and focal lengths, finite principal point inside the image).
void ValidateIntrinsics(const Intrinsics& k);

enum class ProjectStatus {
  kOk,
  kBehindCamera,  // z <= kMinDepth_m: no valid projection
  kNotFinite,     // non-finite input
};

/// Smallest depth for which points are projected [m].
constexpr double kMinDepth_m = 1e-6;

enum class InteractionStatus {
  kOk,
  kBadDepth,   // a depth <= kMinDepth_m or non-finite
  kNotFinite,  // non-finite feature
};

/// Which depth and features the interaction matrix is evaluated at (Chaumette & Hutchinson 2006):
/// current L(s, Z), desired L(s*, Z*), or the mean 0.5 (L(s, Z) + L(s*, Z*)).
enum class DepthChoice { kCurrent, kDesired, kMean };

class PinholeCamera {
 public:
  /// Validates `k` (see ValidateIntrinsics); throws std::invalid_argument on a bad model.
  explicit PinholeCamera(const Intrinsics& k);

  const Intrinsics& intrinsics() const { return k_; }

  /// Projection of a point p_C [m] in camera frame C to absolute pixels. On failure *uv_px is left unchanged.
  ProjectStatus Project(const frames::Vec3& p_C, Vec2* uv_px) const;

  /// Projection to centred pixels (relative to the principal point), the feature convention.
  ProjectStatus ProjectCentred(const frames::Vec3& p_C, Vec2* uv_px) const;

  /// Projection of 4 points to a feature vector (centred px) and their depths z [m]. kOk only if all 4 project.
  ProjectStatus ProjectFeatures(const frames::Vec3 p_C[kNumPoints], Features* s_px, Depths* Z_m) const;

  /// True when absolute pixel (u, v) lies inside the image ([-0.5, width - 0.5] x [-0.5, height - 0.5]).
  bool InImage(const Vec2& uv_px) const;

  /// Interaction matrix (2x6) of one point with centred pixels uv_px and depth Z_m, for a camera twist (v, w) in
  /// camera axes: d(u, v)/dt = L (v, w). With fx = fy = f it is the textbook
  ///   [-f/Z, 0, u/Z, u v/f, -(f^2+u^2)/f, v ; 0, -f/Z, v/Z, (f^2+v^2)/f, -u v/f, -u];
  /// in general it is diag(fx, fy) times the normalised-coordinate matrix, i.e.
  ///   [-fx/Z, 0, u/Z, u v/fy, -(fx^2+u^2)/fx, fx v/fy ; 0, -fy/Z, v/Z, (fy^2+v^2)/fy, -u v/fx, -fy u/fx].
  InteractionStatus PointInteraction(const Vec2& uv_px, double Z_m, Mat26* L) const;

  /// Stacked 8x6 interaction matrix of 4 points (rows 2i, 2i+1 for point i).
  InteractionStatus Interaction(const Features& s_px, const Depths& Z_m, Mat86* L) const;

  /// Stacked interaction matrix with a depth choice: kCurrent uses (s, Z), kDesired (s_star, Z_star), kMean the
  /// average of both matrices. Only the inputs the choice needs are checked.
  InteractionStatus Interaction(DepthChoice choice, const Features& s_px, const Depths& Z_m,
                                const Features& s_star_px, const Depths& Z_star_m, Mat86* L) const;

 private:
  Intrinsics k_;
};

/// The image of a sphere (centre p_C [m] in C, radius r [m]): the projection of its silhouette cone is an
/// ellipse whose centre is NOT the projection of the sphere's centre. With c = p_C and normalised coordinates,
/// the ellipse centre is (c_x c_z, c_y c_z) / (c_z^2 - r^2) and its area pi r^2 sqrt(|c|^2 - r^2) / (c_z^2 -
/// r^2)^(3/2); both are mapped to pixels by the intrinsics.
struct SphereImage {
  Vec2 centre_px = Vec2::Zero();          // ellipse centre, absolute px
  Vec2 centre_centred_px = Vec2::Zero();  // ellipse centre, centred px (the feature convention)
  double area_px2 = 0.0;                  // ellipse area [px^2]
  Mat2 shape_px = Mat2::Zero();           // E with (p - centre)^T E (p - centre) <= 1 inside the ellipse [1/px^2]
};

enum class SphereStatus {
  kOk,
  kNotAnEllipse,  // the sphere is not entirely in front of the camera (c_z <= r), or r <= 0
  kNotFinite,
};

/// Analytic image of a sphere. Real-time safe.
SphereStatus ProjectSphere(const PinholeCamera& camera, const frames::Vec3& p_C, double radius_m, SphereImage* out);

}  // namespace hfv::camera
