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

// The skin's surface seen from the camera: hfv::surface's ray cast, inside the footprint.
class SurfaceSkin : public render::SkinShape {
 public:
  SurfaceSkin(const SceneViewParameters& p) : p_(p), X_WC_(p.X_WC) {}
  bool Hit(const frames::Vec3& dir_C, double* t, frames::Vec3* normal_C) const override {
    frames::Vec3 n_W;
    if (!p_.skin_surface.Raycast(X_WC_.translation(), X_WC_.linear() * dir_C, 1e-4, 10.0, t, &n_W)) return false;
    const frames::Vec3 hit = X_WC_.translation() + *t * (X_WC_.linear() * dir_C);
    if (std::abs(hit.x() - p_.skin_centre_x_m) > 0.5 * p_.skin_size_x_m ||
        std::abs(hit.y() - p_.skin_centre_y_m) > 0.5 * p_.skin_size_y_m) {
      return false;
    }
    *normal_C = X_WC_.linear().transpose() * n_W;
    return true;
  }

 private:
  SceneViewParameters p_;
  frames::Pose X_WC_;
};

}  // namespace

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
  const frames::Vec3 centre_W(p_.skin_centre_x_m, p_.skin_centre_y_m, 0.0);
  skin_C_.centre_C_m = X_CW_ * centre_W;
  skin_C_.normal_C = X_CW_.linear() * frames::Vec3::UnitZ();
  skin_C_.axis_u_C = X_CW_.linear() * frames::Vec3::UnitX();
  skin_C_.half_size_u_m = 0.5 * p_.skin_size_x_m;
  skin_C_.half_size_v_m = 0.5 * p_.skin_size_y_m;
  const surface::SurfaceParameters& sp = p_.skin_surface.Parameters();
  const bool flat_level = sp.shape == surface::Shape::kPlane && sp.tilt_rad == 0.0 && sp.ref_z_m == 0.0;
  if (!flat_level) {
    shape_ = std::make_shared<SurfaceSkin>(p_);
    skin_C_.shape = shape_.get();
  }
}

void SceneView::Compose(const std::array<frames::Pose, kinematics::kMaxJoints>& X_WL, const frames::Pose& X_WT,
                        const std::uint32_t* spot_status, int spot_status_n, render::Scene* out,
                        std::uint32_t ee_hidden_mask) const {
  out->skin = skin_C_;
  // Instrument: RCM -> wrist pitch axis (L5) -> wrist yaw axis (L6) -> tip.
  const frames::Vec3 rcm_C = X_CW_ * p_.X_WR.translation();
  const frames::Vec3 wrist_C = X_CW_ * X_WL[4].translation();
  const frames::Vec3 yaw_C = X_CW_ * X_WL[5].translation();
  const frames::Vec3 tip_C = X_CW_ * X_WT.translation();
  out->num_cylinders = 0;
  out->cylinders[out->num_cylinders++] = render::Cylinder{rcm_C, wrist_C, p_.shaft_radius_m, p_.colour_instrument};
  out->cylinders[out->num_cylinders++] = render::Cylinder{wrist_C, yaw_C, p_.shaft_radius_m, p_.colour_instrument};
  out->cylinders[out->num_cylinders++] =
      render::Cylinder{yaw_C, tip_C, p_.shaft_radius_m / 3.0, p_.colour_instrument};

  out->num_spheres = 0;
  for (size_t i = 0; i < p_.ee_corners_T.size(); ++i) {
    if ((ee_hidden_mask >> i) & 1u) continue;
    out->spheres[out->num_spheres++] =
        render::Sphere{X_CW_ * (X_WT * p_.ee_corners_T[i]), p_.sphere_radius_m, p_.colour_end_effector};
  }
  for (size_t i = 0; i < p_.skin_quartets_W.size(); ++i) {
    const std::uint32_t status = static_cast<int>(i) < spot_status_n ? spot_status[i] : hfv::msg::SPOT_PENDING;
    const render::Rgb8 colour = status == hfv::msg::SPOT_TARGET ? p_.colour_target
                                : status == hfv::msg::SPOT_DONE ? p_.colour_done
                                                                : p_.colour_pending;
    for (const frames::Vec3& c_W : p_.skin_quartets_W[i]) {
      out->spheres[out->num_spheres++] = render::Sphere{X_CW_ * c_W, p_.sphere_radius_m, colour};
    }
  }
}

EeLandmarkTruth SceneView::EeLandmarks(const frames::Pose& X_WT) const {
  EeLandmarkTruth t;
  t.all_in_front = true;
  for (size_t i = 0; i < 4; ++i) {
    t.centres_C_m[i] = X_CW_ * (X_WT * p_.ee_corners_T[i]);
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
