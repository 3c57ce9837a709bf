#include "model/extractor_params.hpp"

#include <stdexcept>
#include <string>

namespace hfv::model {

vision::ExtractorParams MakeExtractorParams(const config::System& system, const Scene& scene) {
  vision::ExtractorParams p;
  p.intrinsics = scene.intrinsics;
  const auto& colours = system.landmarks().colours();
  auto rgb = [](const config::Rgb& c) { return vision::Rgb{int(c.r()), int(c.g()), int(c.b())}; };
  p.blobs.colours = {rgb(colours.end_effector()), rgb(colours.idle()), rgb(colours.target()), rgb(colours.done())};
  p.blobs.blur_sigma_px = system.camera().blur_sigma_px();
  for (int i = 0; i < 4; ++i) {
    p.corners_m[i] = Eigen::Vector2d(scene.landmarks.corners_P[i].x(), scene.landmarks.corners_P[i].y());
  }
  p.sphere_radius_m = scene.landmarks.sphere_radius_m;
  p.skin_landmark_height_m = scene.landmarks.sphere_radius_m;
  p.told_marker_height_m = scene.landmarks.told_marker_height_m;
  p.oracle = system.features().source() == config::ORACLE;
  // The skin quartets' side of the planar ambiguity: their outward normal leans toward the remote centre of
  // motion (the origin of R), at the camera pose the services are told.
  p.skin_quartet.use_side = true;
  p.skin_quartet.side_point_C = scene.X_RC_told.inverse().translation();
  if (p.oracle) {  // the report's procedure: s_d from the true spot frames, seen from the true camera
    const frames::Pose X_CW = scene.X_WC.inverse();
    for (const frames::Pose& X_WS : scene.truth.X_WS) p.oracle_X_CS.push_back(X_CW * X_WS);
  }
  switch (system.features().depth_source()) {
    case config::DEPTH_TRUTH: p.depth = vision::DepthMode::kTruth; break;
    case config::DEPTH_DESIRED: p.depth = vision::DepthMode::kDesired; break;
    default: p.depth = vision::DepthMode::kPnp; break;
  }
  p.track_max_frames = static_cast<int>(system.features().track_max_frames());
  try {
    vision::ValidateExtractorParams(p);
  } catch (const std::invalid_argument& e) {
    config::Issue issue;
    issue.field_path = "landmarks";
    issue.message = std::string(": ") + e.what();
    throw config::ConfigError("profile '" + system.name() + "'", {issue});
  }
  return p;
}

}  // namespace hfv::model
