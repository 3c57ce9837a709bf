// hfv-camera's extractor on the frames hfv-sim renders (services/sim/scene_view + common/render), with the
// default noise: at home and at touchdown on every spot of the default scene, the end-effector features are
// valid and within 0.5 px of the analytic truth, and the target spot's s_d (the running mean over 30 frames at home) is
// close to the truth image of the end-effector quartet with the tip on that spot (same told and true marker
// height); the bounds are set a little above the measured values, which are printed.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ik/ik.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/extractor_params.hpp"
#include "model/model.hpp"
#include "render/render.hpp"
#include "sim/scene_view.hpp"
#include "vision/extractor.hpp"

namespace {

using hfv::frames::Pose;

struct Fixture {
  Fixture()
      : system(hfv::config::LoadSystemConfig("configs/default.pbtxt")),
        scene(system),
        view(hfv::sim::MakeSceneViewParameters(system, scene)),
        renderer(RendererParams()),
        extractor(hfv::model::MakeExtractorParams(system, scene)),
        single(SingleFrameParams()),
        chain(scene.psm) {}

  // The same extractor without the running mean of s_d: each frame's own fit.
  hfv::vision::ExtractorParams SingleFrameParams() const {
    hfv::vision::ExtractorParams p = hfv::model::MakeExtractorParams(system, scene);
    p.sd_average_frames = 1;
    return p;
  }

  hfv::render::RendererParams RendererParams() const {
    hfv::render::RendererParams p;
    p.intrinsics = scene.intrinsics;
    p.noise.noise_sigma_grey = system.camera().noise_sigma_grey();
    p.noise.blur_sigma_px = system.camera().blur_sigma_px();
    p.noise.seed = system.sim().random_seed();  // the sim's own noise
    return p;
  }

  // Renders the arm at joint values q (spot statuses all pending) and runs the extractor.
  const hfv::vision::FrameResult& See(const hfv::kinematics::JointVector& q, uint64_t frame,
                                      hfv::sim::EeLandmarkTruth* truth, const std::uint32_t* status) {
    EXPECT_EQ(hfv::kinematics::ForwardKinematics(scene.psm, q, chain), hfv::kinematics::KinematicsStatus::kOk);
    std::array<Pose, hfv::kinematics::kMaxJoints> X_WL;
    for (int i = 0; i < scene.psm.NumJoints(); ++i) X_WL[i] = scene.X_WR * chain.X_BL[i];
    const Pose X_WT = scene.X_WR * chain.X_BT;
    hfv::render::Scene rs;
    view.Compose(X_WL, X_WT, status, 8, &rs);
    renderer.Render(rs, frame, &image);
    *truth = view.EeLandmarks(X_WT);
    single.Process(image, frame, nullptr);
    return extractor.Process(image, frame, nullptr);
  }

  hfv::config::System system;
  hfv::model::Scene scene;
  hfv::sim::SceneView view;
  hfv::render::Renderer renderer;
  hfv::vision::FeatureExtractor extractor;
  hfv::vision::FeatureExtractor single;  // sd_average_frames = 1
  hfv::kinematics::ChainData chain;
  cv::Mat image;
};

double MaxError(const hfv::camera::Features& s, const hfv::sim::EeLandmarkTruth& t) {
  double e = 0.0;
  for (int i = 0; i < 4; ++i) e = std::max(e, (s.segment<2>(2 * i) - t.image_px[i]).norm());
  return e;
}

// SPOT_* values of idl/hfv.idl: the quartets in their colours with spot `target` the target, those before it
// done, those after it pending.
std::array<std::uint32_t, 8> Statuses(int target) {
  std::array<std::uint32_t, 8> s{};
  for (int i = 0; i < 8; ++i) s[i] = i < target ? 2u : i == target ? 1u : 0u;
  return s;
}

class CameraOnSimFramesAt : public ::testing::TestWithParam<int> {};

const char* StatusName(std::uint32_t s) { return s == 2u ? "done" : s == 1u ? "target" : "idle"; }

// At home (every quartet seen) for kFrames consecutive frames, as the sim renders them (its noise seed, frame
// index = tick): the features of every frame, each spot's s_d from the first frame alone and the running mean
// of s_d after kFrames frames, against the end-effector quartet's truth image with the tip on that spot.
TEST_P(CameraOnSimFramesAt, HomeFeaturesAndEverySpotsDesiredFeatures) {
  constexpr int kFrames = 30;
  Fixture f;
  hfv::sim::EeLandmarkTruth truth;
  const auto status = Statuses(GetParam());
  const size_t n = f.scene.X_WS.size();
  std::vector<double> first_err(n, 0.0), single_max(n, 0.0);
  double e_home_max = 0.0;
  for (int frame = 1; frame <= kFrames; ++frame) {
    const auto& home = f.See(f.scene.q_home, frame, &truth, status.data());
    if (frame == 1 && std::getenv("HFV_SAVE_FRAMES") != nullptr) {
      cv::Mat bgr;
      cv::cvtColor(f.image, bgr, cv::COLOR_RGB2BGR);
      cv::imwrite("/tmp/hfv_home.png", bgr);
    }
    ASSERT_TRUE(home.features.valid) << "frame " << frame << ": points found " << home.features.points_found
                                     << ", rejected " << home.features.points_rejected << ", residual "
                                     << home.features.residual_px;
    e_home_max = std::max(e_home_max, MaxError(home.features.s_px, truth));
    ASSERT_EQ(home.spots.size(), 1u);  // the target quartet only
    EXPECT_EQ(home.spots[0].valid, GetParam() >= 0 && GetParam() < static_cast<int>(n));
    for (size_t i = 0; i < n; ++i) {
      if (static_cast<int>(i) != GetParam()) continue;  // only the target's frame is estimated
      const auto& sp = f.single.last().spots[0];
      ASSERT_TRUE(sp.valid && sp.visible) << "spot " << i << " frame " << frame << ": residual " << sp.residual_px;
      ASSERT_TRUE(home.spots[0].visible) << "spot " << i << " frame " << frame;
      // Truth: the end-effector quartet's image with the tip on the spot (tool frame = spot frame).
      const double e = MaxError(sp.s_d_px, f.view.EeLandmarks(f.scene.X_WS[i]));
      if (frame == 1) first_err[i] = e;
      single_max[i] = std::max(single_max[i], e);
    }
  }
  std::printf("[home] %d frames: feature error max %.3f px\n", kFrames, e_home_max);
  EXPECT_LT(e_home_max, 0.5);
  for (size_t i = 0; i < n; ++i) {
    if (static_cast<int>(i) != GetParam()) continue;
    const auto& sp = f.extractor.last().spots[0];
    EXPECT_EQ(sp.frames_averaged, kFrames) << "spot " << i;
    EXPECT_EQ(sp.restarts, 0) << "spot " << i;
    const double e = MaxError(sp.s_d_px, f.view.EeLandmarks(f.scene.X_WS[i]));
    std::printf("[s_d] spot %zu (%s): first frame %.3f px, single frames max %.3f px, %d-frame mean %.3f px\n", i,
                StatusName(status[i]), first_err[i], single_max[i], sp.frames_averaged, e);
    // Measured over the 7 colourings: single frames up to 0.59 px, the 30-frame mean up to 0.48 px (spot 2, red;
    // what remains is the centroids' fixed bias, which averaging cannot remove). Before the per-colour opponent
    // gain (vision/blobs.hpp, skin_level) a green quartet's s_d erred by up to 1.06 px, 0.90 px averaged.
    EXPECT_LT(single_max[i], 0.7) << "spot " << i;
    EXPECT_LT(e, 0.55) << "spot " << i;
  }
}

INSTANTIATE_TEST_SUITE_P(TargetSpot, CameraOnSimFramesAt, ::testing::Values(-1, 0, 1, 2, 3, 4, 5));

// 30 consecutive frames at home, as the sim renders them (its noise seed, frame index = tick): every frame's
// features are valid and the target spot's s_d is valid (seen, or latched from an earlier frame).
TEST(CameraOnSimFrames, EveryFrameAtHomeIsUsable) {
  Fixture f;
  const auto status = Statuses(0);
  int seen = 0;
  for (uint64_t frame = 0; frame < 30; ++frame) {
    hfv::sim::EeLandmarkTruth truth;
    const auto& r = f.See(f.scene.q_home, frame, &truth, status.data());
    EXPECT_TRUE(r.features.valid) << "frame " << frame;
    ASSERT_EQ(r.spots.size(), 1u);
    EXPECT_TRUE(r.spots[0].valid) << "frame " << frame;
    if (r.spots[0].visible) seen++;
  }
  std::printf("[frames] target quartet fitted in %d of 30 frames\n", seen);
  EXPECT_GT(seen, 25);
}

TEST(CameraOnSimFrames, FeaturesAtTouchdownOnEverySpot) {
  Fixture f;
  hfv::ik::IkWorkspace ws(f.scene.psm);
  for (size_t i = 0; i < f.scene.X_WS.size(); ++i) {
    hfv::kinematics::JointVector q(6);
    hfv::ik::IkOptions options = f.scene.ik.options;
    options.displacement_cap_tick_s = 0.0;  // a far target in one solve
    const auto st = hfv::ik::Solve(f.scene.psm, options, f.scene.X_RT_touchdown(i), f.scene.q_home, ws, q);
    ASSERT_TRUE(st.converged) << "spot " << i;
    hfv::sim::EeLandmarkTruth truth;
    const auto status = Statuses(static_cast<int>(i));
    const auto& r = f.See(q, 10 + i, &truth, status.data());
    if (std::getenv("HFV_SAVE_FRAMES") != nullptr) {
      cv::Mat bgr;
      cv::cvtColor(f.image, bgr, cv::COLOR_RGB2BGR);
      cv::imwrite("/tmp/hfv_touchdown_" + std::to_string(i) + ".png", bgr);
    }
    ASSERT_TRUE(r.features.valid) << "spot " << i << ": points found " << r.features.points_found << ", rejected "
                                  << r.features.points_rejected;
    const double e = MaxError(r.features.s_px, truth);
    std::printf("[touchdown] spot %zu: feature error max %.3f px\n", i, e);
    EXPECT_LT(e, 0.5) << "spot " << i;
  }
}

}  // namespace
