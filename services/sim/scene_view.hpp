// What the endoscope sees of the sim's world, as a render::Scene, and the true image of the end-effector
// landmarks (for the ground-truth topic and the oracle mode). Pure geometry: no Bullet, no DDS.
//
// Frames (docs/METHOD.md §Frames): W world (z up, skin top at z = 0), C camera (OpenCV optical), T tool tip, L_i the
// modified-DH link frames of the PSM, P the landmark plate (T moved by the true marker height along -z_T).
//
// What is drawn:
// - the skin's surface over its footprint (the skin section): a flat, level skin as the rectangle of its plane,
//   any other shape ray-cast through hfv::surface (render::SkinShape), shaded so that its relief shows;
// - the instrument: the shaft from the RCM point to the wrist pitch axis (origin of L_5), the wrist from L_5 to
//   the wrist yaw axis (origin of L_6), the jaw from L_6 to the tip, as capped cylinders (the shaft's diameter
//   from psm.shaft_diameter_m; the wrist has the shaft's, the jaw a third of it). Only what lies inside the
//   patient is drawn: the shaft stops at the RCM (the body wall). The landmark plate itself is not drawn.
// - the four end-effector landmarks: spheres centred at X_WT * CornersInTool(marker_height_m) (true height),
//   except those an injected occlusion hides;
// - the skin quartets: spheres resting on the skin (model::TrueScene::spheres_W: one radius along the local
//   normal above the surface point closest to X_WS_i * corners_P), coloured by the spot's status (pending,
//   target, done; a failed spot is drawn pending: it is not stitched).
//
// The camera's pose: parameters().X_WC (the held endoscope) unless a call passes the moving endoscope's X_WC.
//
// Real-time safety: the constructor allocates and throws std::invalid_argument; Compose and the truth
// functions allocate nothing and never throw. Threads: Compose on one thread at a time (the render path: it
// keeps the skin as seen from the last camera pose other than the parameters'); EeLandmarks on any.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"
#include "render/render.hpp"
#include "surface/surface.hpp"

namespace hfv::config {
class System;
}
namespace hfv::model {
struct Scene;
}

namespace hfv::sim {

struct SceneViewParameters {
  camera::Intrinsics intrinsics;
  frames::Pose X_WC = frames::Pose::Identity();
  frames::Pose X_WR = frames::Pose::Identity();  ///< RCM point = origin of R: where the drawn shaft starts
  double skin_centre_x_m = 0.0, skin_centre_y_m = 0.0;
  double skin_size_x_m = 0.1, skin_size_y_m = 0.1;
  surface::Surface skin_surface;  ///< the true surface (default: the plane z = 0)
  double shaft_radius_m = 0.004;
  double sphere_radius_m = 0.0008;
  std::array<frames::Vec3, 4> ee_corners_T;      ///< end-effector landmark centres in T (true height)
  std::vector<std::array<frames::Vec3, 4>> skin_quartets_W;  ///< per spot, sphere centres in W
  render::Rgb8 colour_end_effector{30, 80, 255};
  render::Rgb8 colour_pending{255, 210, 0};
  render::Rgb8 colour_target{255, 0, 0};
  render::Rgb8 colour_done{0, 200, 0};
  render::Rgb8 colour_instrument{150, 150, 155};
};

/// From a validated config and its Scene.
SceneViewParameters MakeSceneViewParameters(const config::System& system, const model::Scene& scene);

/// True image of the end-effector quartet.
struct EeLandmarkTruth {
  std::array<frames::Vec3, 4> centres_C_m;  ///< sphere centres in C
  std::array<camera::Vec2, 4> image_px;     ///< analytic ellipse centres, relative to the principal point
  bool all_in_front = false;                ///< every sphere entirely in front of the camera
};

/// A curved or tilted skin seen from the camera at X_WC: hfv::surface's ray cast inside the skin's footprint.
class SurfaceSkin final : public render::SkinShape {
 public:
  SurfaceSkin() = default;
  SurfaceSkin(const SceneViewParameters& p, const frames::Pose& X_WC);
  bool Hit(const frames::Vec3& dir_C, double* t, frames::Vec3* normal_C) const override;
  frames::Pose X_WC = frames::Pose::Identity();

 private:
  surface::Surface surface_;
  double centre_x_m_ = 0.0, centre_y_m_ = 0.0, size_x_m_ = 0.0, size_y_m_ = 0.0;
};

class SceneView {
 public:
  /// Throws std::invalid_argument naming the field for a bad parameter (radius, quartet count > 64 spheres).
  explicit SceneView(SceneViewParameters parameters);

  /// The frame's scene: skin, instrument from the link frames X_WL[0..5] and the tip X_WT, the end-effector
  /// quartet and the skin quartets coloured by spot_status (SPOT_* values of idl/hfv.idl; entries beyond
  /// spot_status_n count as pending). End-effector landmark i is left out when bit i of ee_hidden_mask is set
  /// (an injected occlusion, sim.inject_occlusion). Real-time safe.
  void Compose(const std::array<frames::Pose, kinematics::kMaxJoints>& X_WL, const frames::Pose& X_WT,
               const std::uint32_t* spot_status, int spot_status_n, render::Scene* out,
               std::uint32_t ee_hidden_mask = 0) const;
  /// The same from the camera at X_WC (the moving endoscope). Real-time safe (a curved skin's shape is moved,
  /// not allocated).
  void Compose(const frames::Pose& X_WC, const std::array<frames::Pose, kinematics::kMaxJoints>& X_WL,
               const frames::Pose& X_WT, const std::uint32_t* spot_status, int spot_status_n, render::Scene* out,
               std::uint32_t ee_hidden_mask = 0) const;

  /// The end-effector landmarks' true centres in C and their analytic image (camera at parameters().X_WC, or
  /// at X_WC). Real-time safe.
  EeLandmarkTruth EeLandmarks(const frames::Pose& X_WT) const { return EeLandmarks(X_WT, p_.X_WC); }
  EeLandmarkTruth EeLandmarks(const frames::Pose& X_WT, const frames::Pose& X_WC) const;

  const SceneViewParameters& parameters() const { return p_; }
  const camera::PinholeCamera& camera() const { return camera_; }

 private:
  // The skin in C for the camera at X_WC, with `shape` as its ray caster when the skin is not flat and level.
  render::SkinPlane SkinSeenFrom(const frames::Pose& X_CW, const render::SkinShape* shape) const;

  SceneViewParameters p_;
  camera::PinholeCamera camera_;
  frames::Pose X_CW_;
  render::SkinPlane skin_C_;
  std::shared_ptr<const render::SkinShape> shape_;  // a curved or tilted skin (shared by copies: immutable)
  bool flat_level_ = true;
  // The last camera pose other than p_.X_WC that Compose drew from (the render path's own).
  mutable bool moved_valid_ = false;
  mutable frames::Pose moved_X_WC_, moved_X_CW_;
  mutable render::SkinPlane moved_skin_C_;
  mutable SurfaceSkin moved_shape_;
};

}  // namespace hfv::sim
