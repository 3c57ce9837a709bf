#include "sim/scene_view.hpp"

#include <hfv/msg/hfv.h>

#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "hfv/config/system.pb.h"
#include "model/model.hpp"

namespace hfv::sim {
namespace {

render::Rgb8 ToRgb8(const config::Rgb& c) {
  return render::Rgb8{static_cast<std::uint8_t>(c.r()), static_cast<std::uint8_t>(c.g()),
                      static_cast<std::uint8_t>(c.b())};
}

}  // namespace

SurfaceSkin::SurfaceSkin(const SceneViewParameters& p, const frames::Pose& X_WC_)
    : X_WC(X_WC_),
      surface_(p.skin_surface),
      centre_x_m_(p.skin_centre_x_m),
      centre_y_m_(p.skin_centre_y_m),
      size_x_m_(p.skin_size_x_m),
      size_y_m_(p.skin_size_y_m) {}

bool SurfaceSkin::Hit(const frames::Vec3& dir_C, double* t, frames::Vec3* normal_C) const {
  frames::Vec3 n_W;
  if (!surface_.Raycast(X_WC.translation(), X_WC.linear() * dir_C, 1e-4, 10.0, t, &n_W)) return false;
  const frames::Vec3 hit = X_WC.translation() + *t * (X_WC.linear() * dir_C);
  if (std::abs(hit.x() - centre_x_m_) > 0.5 * size_x_m_ || std::abs(hit.y() - centre_y_m_) > 0.5 * size_y_m_) {
    return false;
  }
  *normal_C = X_WC.linear().transpose() * n_W;
  return true;
}

SceneViewParameters MakeSceneViewParameters(const config::System& system, const model::Scene& scene) {
  SceneViewParameters p;
  p.intrinsics = scene.intrinsics;
  p.X_WC = scene.X_WC;
  p.X_WR = scene.X_WR;
  p.skin_centre_x_m = system.skin().centre().x_m();
  p.skin_centre_y_m = system.skin().centre().y_m();
  p.skin_size_x_m = system.skin().size_x_m();
  p.skin_size_y_m = system.skin().size_y_m();
  p.shaft_radius_m = 0.5 * system.psm().shaft_diameter_m();
  p.sphere_radius_m = scene.landmarks.sphere_radius_m;
  p.ee_corners_T = scene.landmarks.CornersInTool(scene.landmarks.marker_height_m);
  p.skin_surface = scene.truth.surface;
  p.skin_quartets_W = scene.truth.spheres_W;  // resting on the surface
  const auto& colours = system.landmarks().colours();
  p.colour_end_effector = ToRgb8(colours.end_effector());
  p.colour_pending = ToRgb8(colours.idle());
  p.colour_target = ToRgb8(colours.target());
  p.colour_done = ToRgb8(colours.done());
  return p;
}

SceneView::SceneView(SceneViewParameters parameters) : p_(std::move(parameters)), camera_(p_.intrinsics) {
  if (!(p_.sphere_radius_m > 0.0)) {
    throw std::invalid_argument("SceneView: sphere_radius_m = " + std::to_string(p_.sphere_radius_m) +
                                ", expected > 0");
  }
  if (!(p_.shaft_radius_m > 0.0)) {
    throw std::invalid_argument("SceneView: shaft_radius_m = " + std::to_string(p_.shaft_radius_m) +
                                ", expected > 0");
  }
  if (4 * (p_.skin_quartets_W.size() + 1) > static_cast<size_t>(render::kMaxSpheres)) {
    throw std::invalid_argument("SceneView: " + std::to_string(p_.skin_quartets_W.size()) +
                                " skin quartets, expected at most " + std::to_string(render::kMaxSpheres / 4 - 1));
  }
  X_CW_ = p_.X_WC.inverse();
  const surface::SurfaceParameters& sp = p_.skin_surface.Parameters();
  flat_level_ = sp.shape == surface::Shape::kPlane && sp.tilt_rad == 0.0 && sp.ref_z_m == 0.0;
  if (!flat_level_) {
    shape_ = std::make_shared<SurfaceSkin>(p_, p_.X_WC);
    moved_shape_ = SurfaceSkin(p_, p_.X_WC);
  }
  skin_C_ = SkinSeenFrom(X_CW_, shape_.get());
}

render::SkinPlane SceneView::SkinSeenFrom(const frames::Pose& X_CW, const render::SkinShape* shape) const {
  render::SkinPlane skin;
  const frames::Vec3 centre_W(p_.skin_centre_x_m, p_.skin_centre_y_m, 0.0);
  skin.centre_C_m = X_CW * centre_W;
  skin.normal_C = X_CW.linear() * frames::Vec3::UnitZ();
  skin.axis_u_C = X_CW.linear() * frames::Vec3::UnitX();
  skin.half_size_u_m = 0.5 * p_.skin_size_x_m;
  skin.half_size_v_m = 0.5 * p_.skin_size_y_m;
  if (!flat_level_) skin.shape = shape;
  return skin;
}

void SceneView::Compose(const std::array<frames::Pose, kinematics::kMaxJoints>& X_WL, const frames::Pose& X_WT,
                        const std::uint32_t* spot_status, int spot_status_n, render::Scene* out,
                        std::uint32_t ee_hidden_mask) const {
  Compose(p_.X_WC, X_WL, X_WT, spot_status, spot_status_n, out, ee_hidden_mask);
}

void SceneView::Compose(const frames::Pose& X_WC, const std::array<frames::Pose, kinematics::kMaxJoints>& X_WL,
                        const frames::Pose& X_WT, const std::uint32_t* spot_status, int spot_status_n,
                        render::Scene* out, std::uint32_t ee_hidden_mask) const {
  // The held endoscope's pose gives the skin computed once; another pose the render path's moved view, which
  // is recomputed when the pose changes (the renderer then recomputes its background: the skin in C changed).
  const bool held = X_WC.matrix() == p_.X_WC.matrix();
  if (!held && !(moved_valid_ && X_WC.matrix() == moved_X_WC_.matrix())) {
    moved_X_WC_ = X_WC;
    moved_X_CW_ = X_WC.inverse();
    moved_shape_.X_WC = X_WC;
    moved_skin_C_ = SkinSeenFrom(moved_X_CW_, &moved_shape_);
    moved_valid_ = true;
  }
  if (!flat_level_) moved_skin_C_.shape = &moved_shape_;  // this object's own (a copy's cache points elsewhere)
  const frames::Pose& X_CW = held ? X_CW_ : moved_X_CW_;
  out->skin = held ? skin_C_ : moved_skin_C_;
  // Instrument: RCM -> wrist pitch axis (L5) -> wrist yaw axis (L6) -> tip.
  const frames::Vec3 rcm_C = X_CW * p_.X_WR.translation();
  const frames::Vec3 wrist_C = X_CW * X_WL[4].translation();
  const frames::Vec3 yaw_C = X_CW * X_WL[5].translation();
  const frames::Vec3 tip_C = X_CW * X_WT.translation();
  out->num_cylinders = 0;
  out->cylinders[out->num_cylinders++] = render::Cylinder{rcm_C, wrist_C, p_.shaft_radius_m, p_.colour_instrument};
  out->cylinders[out->num_cylinders++] = render::Cylinder{wrist_C, yaw_C, p_.shaft_radius_m, p_.colour_instrument};
  out->cylinders[out->num_cylinders++] =
      render::Cylinder{yaw_C, tip_C, p_.shaft_radius_m / 3.0, p_.colour_instrument};

  out->num_spheres = 0;
  for (size_t i = 0; i < p_.ee_corners_T.size(); ++i) {
    if ((ee_hidden_mask >> i) & 1u) continue;
    out->spheres[out->num_spheres++] =
        render::Sphere{X_CW * (X_WT * p_.ee_corners_T[i]), p_.sphere_radius_m, p_.colour_end_effector};
  }
  for (size_t i = 0; i < p_.skin_quartets_W.size(); ++i) {
    const std::uint32_t status = static_cast<int>(i) < spot_status_n ? spot_status[i] : hfv::msg::SPOT_PENDING;
    const render::Rgb8 colour = status == hfv::msg::SPOT_TARGET ? p_.colour_target
                                : status == hfv::msg::SPOT_DONE ? p_.colour_done
                                                                : p_.colour_pending;
    for (const frames::Vec3& c_W : p_.skin_quartets_W[i]) {
      out->spheres[out->num_spheres++] = render::Sphere{X_CW * c_W, p_.sphere_radius_m, colour};
    }
  }
}

EeLandmarkTruth SceneView::EeLandmarks(const frames::Pose& X_WT, const frames::Pose& X_WC) const {
  const frames::Pose X_CW = X_WC.matrix() == p_.X_WC.matrix() ? X_CW_ : frames::Pose(X_WC.inverse());
  EeLandmarkTruth t;
  t.all_in_front = true;
  for (size_t i = 0; i < 4; ++i) {
    t.centres_C_m[i] = X_CW * (X_WT * p_.ee_corners_T[i]);
    camera::SphereImage image;
    if (camera::ProjectSphere(camera_, t.centres_C_m[i], p_.sphere_radius_m, &image) == camera::SphereStatus::kOk) {
      t.image_px[i] = image.centre_centred_px;
    } else {
      t.image_px[i] = camera::Vec2::Zero();
      t.all_in_front = false;
    }
  }
  return t;
}

}  // namespace hfv::sim
