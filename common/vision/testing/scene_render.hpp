// Test support for hfv_vision (tests, bench and the hfv-camera process test, never the service): the default
// scene as hfv-sim draws it, put together for hfv::render from a config and a tool pose, and the analytic truth
// that the extraction is checked against.
//
// What is drawn (camera frame C): the skin rectangle (z = 0 in W, config skin centre and size); each spot's
// quartet, spheres resting on the skin (centre = X_WS * corner + radius * z_W) in the colour of its state; the
// end-effector spheres at X_CT * CornersInTool(marker_height_m) (the true height); the instrument as three
// capped cylinders along -z_T with hfv-sim's radii (services/sim/scene_view.cpp): the jaw (a third of the shaft
// radius, to the wrist yaw axis 10.2 mm above the tip), the wrist (shaft radius, to the pitch axis 19.3 mm above)
// and the shaft (psm.shaft_diameter_m / 2, to 0.15 m above the tip, about the RCM distance at touchdown).
#pragma once

#include <array>
#include <vector>

#include "config/system_config.hpp"
#include "model/model.hpp"
#include "render/render.hpp"
#include "vision/blobs.hpp"

namespace hfv::vision::testing {

struct SceneDraw {
  frames::Pose X_CT = frames::Pose::Identity();  ///< tool tip in C
  bool draw_tool = true;                         ///< end-effector spheres and cylinders
  bool draw_shaft = true;                        ///< the cylinders (false: spheres only)
  std::vector<LandmarkClass> spot_colours;       ///< per spot; empty: all idle; kNone: not drawn
};

class SceneRenderer {
 public:
  /// `noise_sigma` / `blur_sigma` as render::ImageNoise (0: off).
  SceneRenderer(const config::System& system, const model::Scene& scene, double noise_sigma, double blur_sigma,
                std::uint64_t seed = 1);

  render::Scene Build(const SceneDraw& draw) const;
  render::RenderStats Render(const SceneDraw& draw, std::uint64_t frame, cv::Mat* rgb);

  /// End-effector sphere centres in C and their analytic ellipse centres (absolute px) for a tool pose.
  std::array<frames::Vec3, 4> EeCentres(const frames::Pose& X_CT) const;
  std::array<Eigen::Vector2d, 4> EeImage(const frames::Pose& X_CT) const;
  /// Truth s_d (absolute px) and depths of spot i: the tip on the spot, the plate at the told height.
  std::array<Eigen::Vector2d, 4> SpotTargetImage(size_t i, std::array<double, 4>* depth_m = nullptr) const;
  /// Tool tip in C for the home pose and for touchdown on spot i.
  frames::Pose X_CT_home() const;
  frames::Pose X_CT_touchdown(size_t i) const;
  /// Fraction of sphere `k` of `scene` that is visible: changed pixels with and without it in the scene, over
  /// those with it alone on the skin (noise-free renders). 1 when nothing hides it.
  double VisibleFraction(const render::Scene& scene, int k);
  /// Index in Build()'s spheres of end-effector landmark i (0..3).
  int EeSphereIndex(const SceneDraw& draw, int i) const;

  const camera::PinholeCamera& camera() const { return camera_; }
  const model::Scene& scene() const { return scene_; }
  frames::Pose X_CW() const { return X_CW_; }

 private:
  render::Rgb8 Colour(LandmarkClass c) const;

  model::Scene scene_;
  camera::PinholeCamera camera_;
  frames::Pose X_CW_;
  std::array<Rgb, kNumClasses> colours_{};
  double shaft_radius_m_ = 0.004;
  render::SkinPlane skin_;
  render::Renderer renderer_;
  render::Renderer clean_;
};

}  // namespace hfv::vision::testing
