#include "vision/testing/scene_render.hpp"

#include <opencv2/imgproc.hpp>

namespace hfv::vision::testing {

namespace {
render::RendererParams Params(const model::Scene& scene, double noise, double blur, std::uint64_t seed) {
  render::RendererParams p;
  p.intrinsics = scene.intrinsics;
  p.noise.noise_sigma_grey = noise;
  p.noise.blur_sigma_px = blur;
  p.noise.seed = seed;
  return p;
}
}  // namespace

SceneRenderer::SceneRenderer(const config::System& system, const model::Scene& scene, double noise_sigma,
                             double blur_sigma, std::uint64_t seed)
    : scene_(scene),
      camera_(scene.intrinsics),
      X_CW_(scene.X_WC.inverse()),
      renderer_(Params(scene, noise_sigma, blur_sigma, seed)),
      clean_(Params(scene, 0.0, 0.0, seed)) {
  const auto& c = system.landmarks().colours();
  auto rgb = [](const config::Rgb& x) { return Rgb{int(x.r()), int(x.g()), int(x.b())}; };
  colours_ = {rgb(c.end_effector()), rgb(c.idle()), rgb(c.target()), rgb(c.done())};
  shaft_radius_m_ = 0.5 * system.psm().shaft_diameter_m();
  const frames::Vec3 centre_W(system.skin().centre().x_m(), system.skin().centre().y_m(), 0.0);
  skin_.centre_C_m = X_CW_ * centre_W;
  skin_.normal_C = X_CW_.linear() * frames::Vec3::UnitZ();
  skin_.axis_u_C = X_CW_.linear() * frames::Vec3::UnitX();
  skin_.half_size_u_m = 0.5 * system.skin().size_x_m();
  skin_.half_size_v_m = 0.5 * system.skin().size_y_m();
}

render::Rgb8 SceneRenderer::Colour(LandmarkClass c) const {
  const Rgb& x = colours_[static_cast<int>(c) - 1];
  return render::Rgb8{std::uint8_t(x.r), std::uint8_t(x.g), std::uint8_t(x.b)};
}

std::array<frames::Vec3, 4> SceneRenderer::EeCentres(const frames::Pose& X_CT) const {
  const auto corners_T = scene_.landmarks.CornersInTool(scene_.landmarks.marker_height_m);
  std::array<frames::Vec3, 4> out;
  for (int i = 0; i < 4; ++i) out[i] = X_CT * corners_T[i];
  return out;
}

std::array<Eigen::Vector2d, 4> SceneRenderer::EeImage(const frames::Pose& X_CT) const {
  std::array<Eigen::Vector2d, 4> out;
  const auto c = EeCentres(X_CT);
  for (int i = 0; i < 4; ++i) {
    camera::SphereImage img;
    camera::ProjectSphere(camera_, c[i], scene_.landmarks.sphere_radius_m, &img);
    out[i] = img.centre_px;
  }
  return out;
}

std::array<Eigen::Vector2d, 4> SceneRenderer::SpotTargetImage(size_t i, std::array<double, 4>* depth_m) const {
  const auto corners_T = scene_.landmarks.CornersInTool(scene_.landmarks.told_marker_height_m);
  const frames::Pose X_CS = X_CW_ * scene_.X_WS[i];
  std::array<Eigen::Vector2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    const frames::Vec3 p = X_CS * corners_T[k];
    camera::SphereImage img;
    camera::ProjectSphere(camera_, p, scene_.landmarks.sphere_radius_m, &img);
    out[k] = img.centre_px;
    if (depth_m != nullptr) (*depth_m)[k] = p.z();
  }
  return out;
}

frames::Pose SceneRenderer::X_CT_home() const { return X_CW_ * scene_.X_WR * scene_.X_RT_home; }
frames::Pose SceneRenderer::X_CT_touchdown(size_t i) const { return X_CW_ * scene_.X_WS[i]; }

int SceneRenderer::EeSphereIndex(const SceneDraw& draw, int i) const {
  int n = 0;
  for (size_t s = 0; s < scene_.X_WS.size(); ++s) {
    if (draw.spot_colours.empty() || draw.spot_colours[s] != LandmarkClass::kNone) n += 4;
  }
  return n + i;
}

render::Scene SceneRenderer::Build(const SceneDraw& draw) const {
  render::Scene s;
  s.skin = skin_;
  const double r = scene_.landmarks.sphere_radius_m;
  for (size_t i = 0; i < scene_.X_WS.size(); ++i) {
    const LandmarkClass c = draw.spot_colours.empty() ? LandmarkClass::kIdle : draw.spot_colours[i];
    if (c == LandmarkClass::kNone) continue;
    for (const frames::Vec3& p_W : scene_.landmarks.SkinCornersInWorld(scene_.X_WS[i])) {
      s.spheres[s.num_spheres++] = render::Sphere{X_CW_ * (p_W + r * frames::Vec3::UnitZ()), r, Colour(c)};
    }
  }
  if (draw.draw_tool) {
    for (const frames::Vec3& p : EeCentres(draw.X_CT)) {
      s.spheres[s.num_spheres++] = render::Sphere{p, r, Colour(LandmarkClass::kEndEffector)};
    }
    if (draw.draw_shaft) {
      // As hfv-sim's SceneView draws the instrument (straight wrist): the shaft radius from the config, the
      // wrist (pitch axis to yaw axis) as thick as the shaft, the jaw (yaw axis to tip) a third of it.
      const render::Rgb8 grey{150, 150, 155};
      const double r_shaft = shaft_radius_m_;
      auto along = [&](double h) { return draw.X_CT * frames::Vec3(0.0, 0.0, -h); };
      s.cylinders[s.num_cylinders++] = render::Cylinder{along(0.0), along(0.0102), r_shaft / 3.0, grey};
      s.cylinders[s.num_cylinders++] = render::Cylinder{along(0.0102), along(0.0193), r_shaft, grey};
      s.cylinders[s.num_cylinders++] = render::Cylinder{along(0.0193), along(0.15), r_shaft, grey};
    }
  }
  return s;
}

render::RenderStats SceneRenderer::Render(const SceneDraw& draw, std::uint64_t frame, cv::Mat* rgb) {
  return renderer_.Render(Build(draw), frame, rgb);
}

double SceneRenderer::VisibleFraction(const render::Scene& scene, int k) {
  cv::Mat with, without, alone, skin;
  render::Scene minus = scene;
  for (int j = k; j + 1 < minus.num_spheres; ++j) minus.spheres[j] = minus.spheres[j + 1];
  --minus.num_spheres;
  render::Scene only;
  only.skin = scene.skin;
  only.spheres[0] = scene.spheres[k];
  only.num_spheres = 1;
  render::Scene bare;
  bare.skin = scene.skin;
  clean_.Render(scene, 0, &with);
  clean_.Render(minus, 0, &without);
  clean_.Render(only, 0, &alone);
  clean_.Render(bare, 0, &skin);
  cv::Mat d1, d2;
  cv::absdiff(with, without, d1);
  cv::absdiff(alone, skin, d2);
  cv::cvtColor(d1, d1, cv::COLOR_RGB2GRAY);
  cv::cvtColor(d2, d2, cv::COLOR_RGB2GRAY);
  const double n2 = cv::countNonZero(d2);
  return n2 > 0 ? cv::countNonZero(d1) / n2 : 0.0;
}

}  // namespace hfv::vision::testing
