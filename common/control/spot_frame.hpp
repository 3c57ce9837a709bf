// The target spot's frame as hfv-controller uses it, from what it is told (the landmark pattern and the told
// marker height) and what it measures: the camera's estimate of the spot frame, its normal refined in contact
// from the measured force, and the desired features s_d of the plate with the tip on that frame.
//
// Frames: S the spot frame (origin on the skin, z into the skin), C the camera, R the RCM frame. Units SI.
// Why the force refines the normal and why s_d follows it: docs/METHOD.md §Normals ("Desired features").
//
// Real-time safety: no allocation; nothing throws except the constructors' validation (std::invalid_argument).
#pragma once

#include <array>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"

namespace hfv::control {

/// The landmark pattern a spot is marked with and the plate's told height above the tip.
struct SpotPattern {
  std::array<Eigen::Vector2d, 4> corners_m{};  ///< corners (x, y) in the plate frame and in each spot frame [m]
  double sphere_radius_m = 0.0008;
  double told_marker_height_m = 0.006;
};

/// s_d and its depths: the ellipse centres (centred px) of the plate's spheres with the tip at X_CS (plate
/// sphere i at X_CS * (corner_i, -told_marker_height_m)). False if a sphere does not project.
bool PlateOnSpot(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const SpotPattern& pattern,
                 camera::Features* s_d_px, camera::Depths* Z_d_m);

/// The spot frame of a camera estimate (hfv/spot_targets: position, outward normal and corner x axis, all in one
/// frame A): origin at position_A, z = -normal (into the skin), x the x axis made orthogonal to z. Not finite when
/// the x axis is parallel to the normal or either is zero.
frames::Pose SpotFrameOf(const frames::Vec3& position_A, const frames::Vec3& normal_A, const frames::Vec3& x_axis_A);

/// X_AS turned about its origin by the smallest rotation that takes its z axis onto z_new_A (unit or not).
frames::Pose TiltOnto(const frames::Pose& X_AS, const frames::Vec3& z_new_A);

/// The spot centre moved along the camera's line of sight onto the skin as the tool found it: the plane through
/// touch_A (the tip where it first touched the skin) with normal n_A (docs/METHOD.md §Normals, "Depth"). Returns spot_A unchanged when the line of sight
/// runs within ~10 degrees of the plane or the move would exceed max_move_m. All in one frame A.
frames::Vec3 SpotOnTouchPlane(const frames::Vec3& camera_A, const frames::Vec3& spot_A, const frames::Vec3& n_A,
                              const frames::Vec3& touch_A, double max_move_m);

/// The spot frame refitted to its own quartet's image with its normal given: the four sphere centres of X_CS
/// (pattern corners, lifted lift_m out of the skin) are projected, and the frame with z along z_new_C whose
/// centres project nearest those images (least squares over its position and its roll about z_new_C, Gauss-Newton)
/// is returned: with a better normal the same image gives a better depth (docs/METHOD.md §Normals, "Depth").
/// False (out unchanged) if a centre does not project or the solve does not converge.
bool RefitToNormal(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const frames::Vec3& z_new_C,
                   const SpotPattern& pattern, double lift_m, frames::Pose* out);
/// The same, to given sphere image centres (absolute px, corner order) instead of X_CS's own.
bool RefitToNormal(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const frames::Vec3& z_new_C,
                   const SpotPattern& pattern, double lift_m, const std::array<Eigen::Vector2d, 4>& centres_px,
                   frames::Pose* out);

/// Unit vector `from` turned toward `to` (unit or not) by at most max_rad about their common normal.
frames::Vec3 TurnToward(const frames::Vec3& from, const frames::Vec3& to, double max_rad);

struct NormalRefinerParams {
  /// The force directions are averaged: the k-th sample in contact weighs max(1 / k, gain_per_tick), a running
  /// mean that settles into an exponential one with this horizon (a still contact's direction does not move,
  /// and a mean that keeps moving the axis makes the tip slide), (0, 1].
  double gain_per_tick = 0.02;
  double min_force_n = 0.25;    ///< the force must be at least this for its direction to count [N], > 0
  double max_tilt_rad = 0.35;   ///< a force direction further than this from the camera's normal is ignored
  /// A tick whose tip moved more than this across the normal is a sliding one: friction (up to atan(mu) off the
  /// normal) then pulls the force direction along, so it is not used [m per tick], > 0.
  double max_slide_m = 5e-6;
};
/// Throws std::invalid_argument naming the field.
void ValidateNormalRefinerParams(const NormalRefinerParams& p);

/// The inward normal of one spot in R: the camera's estimate until the contact force says better, then the
/// running mean of the measured force directions (it stays, out of contact, for a retry of the same spot).
class NormalRefiner {
 public:
  explicit NormalRefiner(const NormalRefinerParams& p);
  /// Forgets the refinement (a new spot).
  void Reset();
  /// One tick. n_camera_R: the inward normal from the camera's estimate (unit); f_on_skin_R: the filtered force
  /// the tool exerts on the skin, R axes [N]; contact: the law's contact state; tip_step_R: the tip's motion
  /// since the previous tick [m]. Non-finite input is ignored. Returns the inward normal to use (unit).
  const frames::Vec3& Update(const frames::Vec3& n_camera_R, const frames::Vec3& f_on_skin_R, bool contact,
                             const frames::Vec3& tip_step_R);
  const frames::Vec3& normal_R() const { return n_; }
  bool refined() const { return samples_ > 0; }
  int samples() const { return samples_; }

 private:
  NormalRefinerParams p_;
  frames::Vec3 n_ = -frames::Vec3::UnitZ();
  frames::Vec3 sum_ = -frames::Vec3::UnitZ();  // the mean of the force directions (not unit)
  bool have_ = false;
  int samples_ = 0;
};

}  // namespace hfv::control
