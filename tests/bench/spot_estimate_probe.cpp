// How far hfv-camera's estimate of a target spot's frame is from the truth, on frames the sim renders, without
// running the loop: for each config given and each visited spot, the arm at home, that spot's quartet in the
// target colour, `frames` frames through the extractor (its running mean), then, per spot:
//   tan_mm     the centre's error in the true tangent plane (what places the tool off the spot)
//   ray_mm     the centre's error along the camera's line of sight (the depth)
//   img_px     the centre's image offset
//   n_deg      the normal's angle to the true one; resid_px the pose's residual
//   alt_deg    the other pose of the planar ambiguity: its normal's angle, alt_px its residual
//   rcm_deg    the angle from the chosen pose's outward normal to the direction of the remote centre of motion
//              (the side rule of vision/quartet.hpp), altrcm the other pose's
//   plate_deg  the plate pose's mean rotation error over the frames
//   refit_mm   tan_mm after refitting the estimate with the true normal (control::RefitToNormal), refitp_mm with
//              the true normal turned by the plate's rotation error, refitm_mm refitted to the mean sphere centres
// and a summary line. Exit 0 unless a config fails to load.
// Usage: spot_estimate_probe [--frames N] CONFIG...   (e.g. the episodes' config.pbtxt of a deploy/campaign folder)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "camera/pinhole.hpp"
#include "config/system_config.hpp"
#include "control/spot_frame.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/extractor_params.hpp"
#include "model/model.hpp"
#include "render/render.hpp"
#include "sim/scene_view.hpp"
#include "vision/extractor.hpp"

namespace {

using hfv::frames::Pose;
using hfv::frames::Vec3;

double Deg(double rad) { return rad * 180.0 / M_PI; }

}  // namespace

int main(int argc, char** argv) {
  int frames = 30;
  std::vector<std::string> configs;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--frames") == 0 && i + 1 < argc) {
      frames = std::atoi(argv[++i]);
    } else {
      configs.emplace_back(argv[i]);
    }
  }
  if (configs.empty()) {
    std::fprintf(stderr, "usage: spot_estimate_probe [--frames N] CONFIG...\n");
    return 2;
  }
  std::printf("%-20s %4s %8s %8s %8s %8s %8s %8s %8s %8s %8s %8s %8s %8s %8s\n", "config", "spot", "tan_mm", "ray_mm", "img_px",
              "n_deg", "resid_px", "alt_deg", "alt_px", "rcm_deg", "altrcm", "plate_deg", "refit_mm", "refitp_mm", "refitm_mm");
  std::vector<double> tan_all;
  for (const std::string& path : configs) {
    try {
      const hfv::config::System system = hfv::config::LoadSystemConfig(path);
      const hfv::model::Scene scene(system);
      hfv::sim::SceneView view(hfv::sim::MakeSceneViewParameters(system, scene));
      hfv::render::RendererParams rp;
      rp.intrinsics = scene.intrinsics;
      rp.noise.noise_sigma_grey = system.camera().noise_sigma_grey();
      rp.noise.blur_sigma_px = system.camera().blur_sigma_px();
      rp.noise.seed = system.sim().random_seed();
      hfv::render::Renderer renderer(rp);
      hfv::kinematics::ChainData chain(scene.psm);
      hfv::kinematics::ForwardKinematics(scene.psm, scene.q_home, chain);
      std::array<Pose, hfv::kinematics::kMaxJoints> X_WL;
      for (int i = 0; i < scene.psm.NumJoints(); ++i) X_WL[i] = scene.X_WR * chain.X_BL[i];
      const Pose X_WT = scene.X_WR * chain.X_BT;
      const hfv::camera::PinholeCamera camera(scene.intrinsics);
      size_t visit = scene.X_WS.size();
      if (system.task().spots_to_visit() > 0) visit = std::min<size_t>(visit, system.task().spots_to_visit());
      for (size_t k = 0; k < visit; ++k) {
        hfv::vision::FeatureExtractor extractor(hfv::model::MakeExtractorParams(system, scene));
        std::array<std::uint32_t, 8> status{};
        for (int i = 0; i < 8; ++i) status[i] = i < static_cast<int>(k) ? 2u : i == static_cast<int>(k) ? 1u : 0u;
        cv::Mat image;
        const Eigen::Matrix3d R_CT_true = (scene.X_WC.inverse() * X_WT).linear();
        Vec3 plate_err = Vec3::Zero();
        int plate_n = 0;
        for (int f = 1; f <= frames; ++f) {
          hfv::render::Scene rs;
          view.Compose(X_WL, X_WT, status.data(), 8, &rs);
          renderer.Render(rs, static_cast<uint64_t>(f), &image);
          const auto& r = extractor.Process(image, static_cast<uint64_t>(f), nullptr);
          if (r.features.pose_ok && r.features.valid) {
            plate_err += hfv::frames::LogSO3(r.features.X_CP.linear() * R_CT_true.transpose());
            ++plate_n;
          }
        }
        if (plate_n > 0) plate_err /= plate_n;
        const auto& sp = extractor.last().spots[0];
        if (!sp.valid) {
          std::printf("%-20s %4zu  no estimate\n", path.c_str(), k);
          continue;
        }
        const Pose X_CS_true = scene.X_WC.inverse() * scene.X_WS[k];
        const Vec3 n_true_C = -X_CS_true.linear().col(2);  // out of the skin
        const Vec3 d = sp.position_C_m - X_CS_true.translation();
        const Vec3 ray = X_CS_true.translation().normalized();
        const Vec3 tan = d - d.dot(n_true_C) * n_true_C;
        Eigen::Vector2d a, b;
        camera.Project(sp.position_C_m, &a);
        camera.Project(X_CS_true.translation(), &b);
        const double n_err = std::acos(std::clamp(sp.normal_C.normalized().dot(n_true_C), -1.0, 1.0));
        const double alt_err = std::acos(std::clamp(sp.other_normal_C.normalized().dot(n_true_C), -1.0, 1.0));
        const Vec3 rcm_C = scene.X_RC_told.inverse().translation();
        const Vec3 to_rcm = (rcm_C - sp.position_C_m).normalized();
        const double rcm = std::acos(std::clamp(sp.normal_C.normalized().dot(to_rcm), -1.0, 1.0));
        const double alt_rcm = std::acos(std::clamp(sp.other_normal_C.normalized().dot(to_rcm), -1.0, 1.0));
        // Refit with the true normal, and with the true normal turned by the plate's mean rotation error.
        hfv::control::SpotPattern pattern;
        for (int i = 0; i < 4; ++i) pattern.corners_m[i] = scene.landmarks.corners_P[i].head<2>();
        auto refit_tan = [&](const Vec3& z_C) {
          Pose X;
          if (!hfv::control::RefitToNormal(camera, sp.X_CS, z_C, pattern, scene.landmarks.sphere_radius_m, &X)) return -1.0;
          const Vec3 e = X.translation() - X_CS_true.translation();
          return (e - e.dot(n_true_C) * n_true_C).norm() * 1e3;
        };
        const Vec3 z_true_C = X_CS_true.linear().col(2);
        const double refit = refit_tan(z_true_C);
        const double refit_p = refit_tan(hfv::frames::ExpSO3(plate_err) * z_true_C);
        double refit_m = -1.0;
        {
          Pose X;
          if (hfv::control::RefitToNormal(camera, sp.X_CS, z_true_C, pattern, scene.landmarks.sphere_radius_m,
                                          sp.centres_px, &X)) {
            const Vec3 e = X.translation() - X_CS_true.translation();
            refit_m = (e - e.dot(n_true_C) * n_true_C).norm() * 1e3;
          }
        }
        std::printf("%-20s %4zu %8.3f %8.3f %8.3f %8.2f %8.3f %8.2f %8.3f %8.2f %8.2f %8.2f %8.3f %8.3f %8.3f\n", path.c_str(), k,
                    tan.norm() * 1e3, d.dot(ray) * 1e3, (a - b).norm(), Deg(n_err), sp.residual_px, Deg(alt_err),
                    sp.other_residual_px, Deg(rcm), Deg(alt_rcm), Deg(plate_err.norm()), refit, refit_p, refit_m);
        tan_all.push_back(tan.norm());
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s: %s\n", path.c_str(), e.what());
      return 1;
    }
  }
  std::sort(tan_all.begin(), tan_all.end());
  if (!tan_all.empty()) {
    int over = 0;
    for (double t : tan_all) over += t > 0.3e-3;
    std::printf("spots %zu: tangential error median %.3f mm, max %.3f mm, over 0.3 mm: %d\n", tan_all.size(),
                tan_all[tan_all.size() / 2] * 1e3, tan_all.back() * 1e3, over);
  }
  return 0;
}
