// Ordering and 3D location of one landmark quartet from the image centres of its four spheres.
//
// The four landmarks sit at the corners of a known irregular planar quadrilateral (config landmarks.corners: no
// rotational or mirror symmetry), in a quartet frame Q whose z = 0 plane holds the sphere centres:
// - the end-effector plate: Q = P (corners_P, z_P = z_T, out of the tip, away from the camera);
// - a skin quartet: Q = S_i moved by the sphere radius out of the skin (the spheres rest on it), z_Q = z_S into
//   the skin, away from the camera.
// In both cases the quartet is seen from the side its +z points away from: (R_CQ e_z) . t_CQ > 0 ("facing").
//
// Rule (only projective geometry and the known shape; docs/METHOD.md §Features, "Quartets"):
// 1. Each of the 24 assignments of image points to model corners is scored by how far the first two columns of
//    its exact homography (normalised image coordinates) are from a scaled rotation (h1 . h2 = 0, |h1| = |h2|).
// 2. The best `candidates` assignments are solved with IPPE (IppePoses). A pose must face the camera; with an
//    expected normal the pose nearest it is taken (within max_normal_error_rad); else with QuartetParams::use_side
//    the side rule; else the facing pose with the lower reprojection error. The measured points are then
//    corrected by each sphere's offset between ellipse centre and projected centre (camera::ProjectSphere) and
//    the pose re-solved once, so that it describes sphere centres.
// 3. Residual: RMS distance [px] between the measured centres and the spheres' analytic ellipse centres at the
//    fitted pose. Confident only when the best residual is at most max_residual_px and the second-best
//    assignment's residual is at least max(min_ambiguity_ratio * best, min_second_residual_px).
//
// Allocates nothing (fixed-size Eigen only). Never throws for finite input; returns ok = false on failure.
#pragma once

#include <Eigen/Core>

#include <array>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"

namespace hfv::vision {

struct QuartetParams {
  double max_residual_px = 1.0;         ///< best assignment's RMS residual must be at most this
  double min_ambiguity_ratio = 4.0;     ///< second best / best residual must be at least this ...
  double min_second_residual_px = 2.0;  ///< ... and the second best at least this
  int candidates = 3;                   ///< assignments solved with IPPE after the homography ranking, 2..24
  double max_normal_error_rad = 0.6;    ///< with an expected normal: largest accepted deviation
  /// Without an expected normal, the side the quartet's outward normal (-z_Q) leans to: when `use_side`, of the
  /// two facing poses the one whose outward normal is nearer the direction from the quartet to `side_point_C` is
  /// taken, unless the other fits clearly better (its residual below side_keep_ratio times less and side_keep_px
  /// less than the side's). A skin quartet: the instrument's remote centre of motion, through which the tool
  /// reaches the spot (the skin it works on faces it), as the camera is told it.
  bool use_side = false;
  frames::Vec3 side_point_C = frames::Vec3::Zero();
  double side_keep_ratio = 4.0;
  double side_keep_px = 0.5;
};

/// Throws std::invalid_argument naming the field.
void ValidateQuartetParams(const QuartetParams& p);

struct QuartetFit {
  bool ok = false;         ///< a facing pose was found
  bool confident = false;  ///< ok, residual small and the assignment unambiguous
  std::array<int, 4> order{{0, 1, 2, 3}};  ///< order[i]: index of the input point that is model corner i
  frames::Pose X_CQ = frames::Pose::Identity();
  double residual_px = 0.0;         ///< RMS residual of the chosen assignment and pose
  double second_residual_px = 0.0;  ///< best residual of any other assignment (1e9 if none)
  double other_pose_residual_px = 0.0;  ///< residual of the other IPPE pose of the chosen assignment (1e9: none)
  frames::Vec3 other_pose_normal_C = frames::Vec3::Zero();  ///< its z axis in C
};

/// `points_px`: the four measured ellipse centres, absolute px, any order. `corners_m`: the model corners (x, y)
/// in Q [m]. `radius_m`: sphere radius. `expected_normal_C`: z_Q expected in C (unit), or nullptr.
QuartetFit FitQuartet(const camera::PinholeCamera& camera, const std::array<Eigen::Vector2d, 4>& points_px,
                      const std::array<Eigen::Vector2d, 4>& corners_m, double radius_m,
                      const frames::Vec3* expected_normal_C, const QuartetParams& params);

/// One sphere of a tracked quartet hidden or rejected: the pose that puts three known spheres onto their measured
/// ellipse centres, continued from the previous frame's pose (`prior`). Gauss-Newton on the 6 pose parameters
/// (a numeric Jacobian of the analytic ellipse centres), with a weak pull towards the prior of 1 px per
/// `prior_scale_m` [m] and per `prior_scale_rad` [rad]: three points fix a pose only up to the near-degenerate
/// depth of a small plate, and the prior keeps that direction where it was.
struct QuartetTrack {
  bool ok = false;          ///< converged, facing the camera
  frames::Pose X_CQ = frames::Pose::Identity();
  double residual_px = 0.0;  ///< RMS distance of the three measured centres from the fitted ones
  double step_m = 0.0;       ///< translation from the prior [m]
  double step_rad = 0.0;     ///< rotation from the prior [rad]
};
QuartetTrack TrackQuartet(const camera::PinholeCamera& camera, const frames::Pose& prior,
                          const std::array<Eigen::Vector2d, 3>& points_px, const std::array<int, 3>& corner_of,
                          const std::array<Eigen::Vector2d, 4>& corners_m, double radius_m,
                          double prior_scale_m = 0.005, double prior_scale_rad = 0.1);

/// Analytic ellipse centres (absolute px) of the four spheres of a quartet at pose X_CQ. False if one fails.
bool QuartetImage(const camera::PinholeCamera& camera, const frames::Pose& X_CQ,
                  const std::array<Eigen::Vector2d, 4>& corners_m, double radius_m,
                  std::array<Eigen::Vector2d, 4>* centres_px);

/// IPPE (Collins and Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 2014) for four points of the plane
/// z = 0 of Q, in order: `image_px[i]` is the image (absolute px, no distortion) of `corners_m[i]`. From the exact
/// homography's Jacobian at the model's centroid come the two poses X_CQ of the planar ambiguity, each with its
/// translation by linear least squares over the four points; the one with the lower reprojection error first.
/// Returns 2, or 0 when the configuration is degenerate (collinear points, a point at infinity).
int IppePoses(const camera::PinholeCamera& camera, const std::array<Eigen::Vector2d, 4>& corners_m,
              const std::array<Eigen::Vector2d, 4>& image_px, std::array<frames::Pose, 2>* poses);

/// How well a quartet pose is known from its image: with independent image noise of `sigma_px` [px] on each
/// ellipse centre, the first-order covariance sigma^2 (J^T J)^-1 of the pose (J: the 8 x 6 derivative of the
/// four ellipse centres by a small motion X_CQ * exp(v, w), v and w in Q). normal_sigma_rad: the standard
/// deviation of the tilt of z_Q along its worst direction; position_sigma_m: of the origin's position (root of
/// the covariance's trace). ok = false if the pose does not project or J is degenerate. Allocates nothing.
struct PoseUncertainty {
  bool ok = false;
  double normal_sigma_rad = 0.0;
  double position_sigma_m = 0.0;
};
PoseUncertainty QuartetUncertainty(const camera::PinholeCamera& camera, const frames::Pose& X_CQ,
                                   const std::array<Eigen::Vector2d, 4>& corners_m, double radius_m, double sigma_px);

}  // namespace hfv::vision
