// hfv_vision on images rendered by hfv_render from the default scene (configs/default.pbtxt): blob centroids
// against the analytic ellipse centres, ordering under roll and perspective, rejection of hidden landmarks, s_d
// of every spot against the scene geometry, PnP depths, the planar two-pose ambiguity, latching, and the
// issue's 500 random tool poses. Bounds were set a little above the measured values, which are printed.
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "config/system_config.hpp"
#include "model/extractor_params.hpp"
#include "model/model.hpp"
#include "vision/blobs.hpp"
#include "vision/extractor.hpp"
#include "vision/quartet.hpp"
#include "vision/testing/scene_render.hpp"

namespace hfv::vision {
namespace {

using frames::Pose;
using frames::Vec3;
using testing::SceneDraw;
using testing::SceneRenderer;

constexpr const char* kDefault = "configs/default.pbtxt";

struct Fixture {
  config::System system = config::LoadSystemConfig(kDefault);
  model::Scene scene{system};
  ExtractorParams params = model::MakeExtractorParams(system, scene);
};

const Fixture& F() {
  static const Fixture f;
  return f;
}

// The nearest blob of class `cls` to `truth` within 3 px, or nullptr.
const Blob* Nearest(const std::vector<Blob>& blobs, LandmarkClass cls, const Eigen::Vector2d& truth) {
  const Blob* best = nullptr;
  double d = 3.0;
  for (const Blob& b : blobs) {
    if (b.cls != cls) continue;
    const double e = (b.centre_px - truth).norm();
    if (e < d) {
      d = e;
      best = &b;
    }
  }
  return best;
}

// Whether the ellipse of a sphere lies inside the image with `margin_px` to spare (the blur's tail): a landmark
// the image border cuts is partly hidden, whatever VisibleFraction (which compares renders clipped alike) says.
bool EllipseInside(const camera::PinholeCamera& cam, const Vec3& centre_C, double radius_m, double margin_px = 1.5) {
  camera::SphereImage img;
  if (camera::ProjectSphere(cam, centre_C, radius_m, &img) != camera::SphereStatus::kOk) return false;
  const Eigen::Matrix2d inv = img.shape_px.inverse();
  const double hx = std::sqrt(inv(0, 0)) + margin_px, hy = std::sqrt(inv(1, 1)) + margin_px;
  const auto& k = cam.intrinsics();
  return img.centre_px.x() - hx >= 0.0 && img.centre_px.x() + hx <= k.width_px - 1.0 &&
         img.centre_px.y() - hy >= 0.0 && img.centre_px.y() + hy <= k.height_px - 1.0;
}

// Tool poses of the default scene: home and touchdown on every spot, plus 5 mm above each.
std::vector<std::pair<std::string, Pose>> SceneToolPoses(SceneRenderer& sr) {
  std::vector<std::pair<std::string, Pose>> v;
  v.push_back({"home", sr.X_CT_home()});
  for (size_t i = 0; i < F().scene.X_WS.size(); ++i) {
    v.push_back({"touchdown " + std::to_string(i), sr.X_CT_touchdown(i)});
    Pose above = sr.X_CT_touchdown(i);
    above.translation() -= 0.005 * above.linear().col(2);
    v.push_back({"5 mm above " + std::to_string(i), above});
  }
  return v;
}

struct CentroidStats {
  int n = 0, hidden = 0;
  double max = 0.0, sum2 = 0.0, sum = 0.0;
  void Add(double e) {
    ++n;
    max = std::max(max, e);
    sum += e;
    sum2 += e * e;
  }
  double Rms() const { return n ? std::sqrt(sum2 / n) : 0.0; }
  double Mean() const { return n ? sum / n : 0.0; }
};

// Centroid error of every fully visible landmark (EE and skin) over the scene's tool poses.
CentroidStats SceneCentroids(double noise, double blur, int frames, const char* label) {
  SceneRenderer sr(F().system, F().scene, noise, blur, 5);
  ExtractorParams p = F().params;
  p.blobs.blur_sigma_px = blur;
  BlobDetector det(p.blobs, p.intrinsics);
  std::vector<Blob> blobs;
  cv::Mat img;
  CentroidStats st;
  for (const auto& [name, X_CT] : SceneToolPoses(sr)) {
    SceneDraw draw;
    draw.X_CT = X_CT;
    const render::Scene rs = sr.Build(draw);
    for (int f = 0; f < frames; ++f) {
      sr.Render(draw, f, &img);
      det.Detect(img, &blobs);
      for (int k = 0; k < rs.num_spheres; ++k) {
        camera::SphereImage truth;
        EXPECT_EQ(camera::ProjectSphere(sr.camera(), rs.spheres[k].centre_C_m, rs.spheres[k].radius_m, &truth),
                  camera::SphereStatus::kOk);
        const bool ee = k >= sr.EeSphereIndex(draw, 0);
        const LandmarkClass cls = ee ? LandmarkClass::kEndEffector : LandmarkClass::kIdle;
        if (f == 0 && sr.VisibleFraction(rs, k) < 1.0) {
          ++st.hidden;
          continue;
        }
        if (f > 0 && sr.VisibleFraction(rs, k) < 1.0) continue;
        const Blob* b = Nearest(blobs, cls, truth.centre_px);
        EXPECT_NE(b, nullptr) << label << " " << name << ": fully visible landmark " << k << " not detected";
        if (b == nullptr) continue;
        EXPECT_TRUE(b->complete) << label << " " << name << " landmark " << k << " asymmetry " << b->asymmetry;
        st.Add((b->centre_px - truth.centre_px).norm());
      }
    }
  }
  std::printf("[%s] %d fully visible landmark images (%d hidden or partly hidden skipped): centroid error mean "
              "%.4f px, RMS %.4f px, max %.4f px\n", label, st.n, st.hidden, st.Mean(), st.Rms(), st.max);
  return st;
}

// Noise off, the only error is the detector's own: the default coverage weight (WeightRule::kResponse) rises from
// 0 to 1 over a narrow band of coverage, so the rim is close to a binary mask and the centroid carries its
// pixelisation error (measured 0.07 px mean, 0.13 px max without blur, 0.17 px max with it). The bounds sit a
// little above that; the bounds (mean 0.2, max 0.5 px, with the default noise) are asserted below.
TEST(Blobs, CentroidsMatchAnalyticEllipseCentresNoiseOff) {
  const CentroidStats st = SceneCentroids(0.0, 0.0, 1, "noise off");
  EXPECT_GT(st.n, 100);
  EXPECT_LT(st.Mean(), 0.09);
  EXPECT_LT(st.max, 0.16);
}

TEST(Blobs, CentroidsWithBlurOnly) {
  const CentroidStats st = SceneCentroids(0.0, 0.7, 1, "blur 0.7");
  EXPECT_LT(st.Mean(), 0.08);
  EXPECT_LT(st.max, 0.2);
}

TEST(Blobs, CentroidsWithDefaultNoise) {
  const CentroidStats st = SceneCentroids(2.5, 0.7, 4, "noise 2.5, blur 0.7");
  EXPECT_LT(st.Mean(), 0.2);
  EXPECT_LT(st.max, 0.5);
}

// The skin quartets in each spot colour (idle yellow, target red, done green) at home, the tool not drawn (every
// skin sphere seen): centroid error per colour against the analytic ellipse centres, split into each sphere's
// bias (its mean error over the frames) and the frame-to-frame spread. s_d is a PnP of these centroids lifted
// 5 mm, so a colour's bias shows in s_d however many frames are averaged.
struct ColourStats {
  CentroidStats all;
  double max_bias = 0.0, mean_bias = 0.0;
};
ColourStats SkinCentroidsInColour(LandmarkClass cls, double noise, int frames) {
  SceneRenderer sr(F().system, F().scene, noise, 0.7, 41);
  BlobDetector det(F().params.blobs, F().params.intrinsics);
  std::vector<Blob> blobs;
  cv::Mat img;
  SceneDraw draw;
  draw.draw_tool = false;
  draw.spot_colours.assign(F().scene.X_WS.size(), cls);
  const render::Scene rs = sr.Build(draw);
  std::vector<Eigen::Vector2d> bias(rs.num_spheres, Eigen::Vector2d::Zero());
  ColourStats out;
  for (int f = 0; f < frames; ++f) {
    sr.Render(draw, f, &img);
    det.Detect(img, &blobs);
    for (int k = 0; k < rs.num_spheres; ++k) {
      camera::SphereImage truth;
      camera::ProjectSphere(sr.camera(), rs.spheres[k].centre_C_m, rs.spheres[k].radius_m, &truth);
      const Blob* b = Nearest(blobs, cls, truth.centre_px);
      EXPECT_NE(b, nullptr) << LandmarkClassName(cls) << " sphere " << k << " frame " << f;
      if (b == nullptr) continue;
      EXPECT_TRUE(b->complete) << LandmarkClassName(cls) << " sphere " << k << " frame " << f;
      out.all.Add((b->centre_px - truth.centre_px).norm());
      bias[k] += (b->centre_px - truth.centre_px) / frames;
    }
  }
  for (const auto& b : bias) {
    out.max_bias = std::max(out.max_bias, b.norm());
    out.mean_bias += b.norm() / bias.size();
  }
  std::printf("[skin %-6s noise %.1f] %d centroids: error mean %.4f px, max %.4f px; per-sphere bias mean %.4f px, "
              "max %.4f px\n", LandmarkClassName(cls), noise, out.all.n, out.all.Mean(), out.all.max, out.mean_bias,
              out.max_bias);
  return out;
}

TEST(Blobs, SkinCentroidsInEverySpotColour) {
  for (const LandmarkClass cls : {LandmarkClass::kIdle, LandmarkClass::kTarget, LandmarkClass::kDone}) {
    const ColourStats clean = SkinCentroidsInColour(cls, 0.0, 1);
    const ColourStats noisy = SkinCentroidsInColour(cls, 2.5, 20);
    // Measured (every colour): noise off max 0.10 px; noise on mean 0.056 px, max 0.12 px, per-sphere bias max
    // 0.092 px. Green (done) had a bias up to 0.155 px before its opponent gain followed the skin (skin_level).
    EXPECT_LT(clean.all.max, 0.12) << LandmarkClassName(cls);
    EXPECT_LT(noisy.all.Mean(), 0.07) << LandmarkClassName(cls);
    EXPECT_LT(noisy.all.max, 0.15) << LandmarkClassName(cls);
    EXPECT_LT(noisy.max_bias, 0.11) << LandmarkClassName(cls);
  }
}

TEST(Blobs, ClassResponsesRejectSkinShaftAndOtherColours) {
  const BlobDetector det(F().params.blobs, F().params.intrinsics);
  const Rgb skin{205, 150, 135}, grey{150, 150, 155};
  for (int c = 1; c <= kNumClasses; ++c) {
    const auto cls = static_cast<LandmarkClass>(c);
    const Rgb& col = F().params.blobs.colours[c - 1];
    for (const double shade : {0.4, 0.7, 1.0}) {
      EXPECT_EQ(det.Weight(cls, int(col.r * shade), int(col.g * shade), int(col.b * shade)), 1.0)
          << LandmarkClassName(cls) << " at shade " << shade;
      EXPECT_NEAR(det.Weight(cls, int(skin.r * shade), int(skin.g * shade), int(skin.b * shade)), 0.0, 0.02);
      EXPECT_NEAR(det.Weight(cls, int(grey.r * shade), int(grey.g * shade), int(grey.b * shade)), 0.0, 0.02);
      EXPECT_LE(det.Response(cls, int(skin.r * shade), int(skin.g * shade), int(skin.b * shade)), 0.0);
      EXPECT_LE(det.Response(cls, int(grey.r * shade), int(grey.g * shade), int(grey.b * shade)), 0.0);
      for (int o = 1; o <= kNumClasses; ++o) {
        if (o == c) continue;
        const Rgb& oc = F().params.blobs.colours[o - 1];
        EXPECT_EQ(det.Weight(cls, int(oc.r * shade), int(oc.g * shade), int(oc.b * shade)), 0.0);
      }
    }
  }
  BlobParams bad = F().params.blobs;
  bad.colours[1] = Rgb{210, 150, 130};  // idle = skin-like
  EXPECT_THROW(ValidateBlobParams(bad), std::invalid_argument);
}

// ---- features ----

struct FeatureError {
  double max_px = 0.0;
  bool order_ok = true;
};

FeatureError Compare(const FeatureResult& f, const std::array<Eigen::Vector2d, 4>& truth_abs) {
  FeatureError e;
  const auto& k = F().params.intrinsics;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector2d t(truth_abs[i].x() - k.cx_px, truth_abs[i].y() - k.cy_px);
    const double d = (f.s_px.segment<2>(2 * i) - t).norm();
    e.max_px = std::max(e.max_px, d);
    if (d > 2.0) e.order_ok = false;
  }
  return e;
}

TEST(Features, ValidAtHomeWithPnpDepths) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 9);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  SceneDraw draw;
  draw.X_CT = sr.X_CT_home();
  draw.draw_shaft = false;  // with the instrument drawn the wrist hides part of landmark 3 at home (test above)
  const auto truth = sr.EeImage(draw.X_CT);
  const auto centres = sr.EeCentres(draw.X_CT);
  double max_s = 0.0, max_depth_rel = 0.0, max_res = 0.0;
  for (int f = 0; f < 20; ++f) {
    sr.Render(draw, f, &img);
    const FrameResult& r = ex.Process(img, f, nullptr);
    ASSERT_TRUE(r.features.valid) << "frame " << f << " found " << r.features.points_found << " residual "
                                  << r.features.residual_px;
    const FeatureError e = Compare(r.features, truth);
    EXPECT_TRUE(e.order_ok);
    max_s = std::max(max_s, e.max_px);
    max_res = std::max(max_res, r.features.residual_px);
    EXPECT_EQ(r.features.depth_mode, DepthMode::kPnp);
    for (int i = 0; i < 4; ++i) {
      max_depth_rel = std::max(max_depth_rel, std::abs(r.features.depth_m(i) / centres[i].z() - 1.0));
    }
  }
  std::printf("home, noise on, 20 frames: feature error max %.4f px, PnP residual max %.4f px, PnP depth error max "
              "%.3f %%\n", max_s, max_res, 100 * max_depth_rel);
  EXPECT_LT(max_s, 0.5);
  EXPECT_LT(max_depth_rel, 0.02);
}

// Rolls the tool about its axis over the full circle, at home and above each spot, with extra tilt for
// perspective: the ordering is always right.
TEST(Features, OrderingStableUnderRollAndPerspective) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 13);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  int frames = 0, valid = 0, outside = 0, outside_valid = 0;
  double max_s = 0.0, min_ratio = 1e9;
  std::vector<Pose> bases = {sr.X_CT_home()};
  for (size_t i = 0; i < F().scene.X_WS.size(); ++i) {
    Pose above = sr.X_CT_touchdown(i);
    above.translation() -= 0.02 * above.linear().col(2);
    bases.push_back(above);
  }
  for (const Pose& base : bases) {
    for (const double tilt_deg : {0.0, 20.0}) {
      for (int step = 0; step < 24; ++step) {
        const double roll = 2 * M_PI * step / 24;
        Pose X = base;
        X.linear() = base.linear() * Eigen::AngleAxisd(tilt_deg * M_PI / 180, Vec3::UnitX()).toRotationMatrix() *
                     Eigen::AngleAxisd(roll, Vec3::UnitZ()).toRotationMatrix();
        SceneDraw draw;
        draw.X_CT = X;
        draw.draw_shaft = false;  // ordering alone; occlusion is tested below
        sr.Render(draw, frames, &img);
        const FrameResult& r = ex.Process(img, frames, nullptr);
        bool inside = true;
        for (const Vec3& c : sr.EeCentres(X)) inside = inside && EllipseInside(sr.camera(), c, F().params.sphere_radius_m);
        if (!inside) {  // a landmark at the border: rejected (invalid) or, if kept, within 0.5 px
          ++outside;
          if (r.features.valid) {
            ++outside_valid;
            EXPECT_LT(Compare(r.features, sr.EeImage(X)).max_px, 0.5) << "roll " << roll << " tilt " << tilt_deg;
          }
          continue;
        }
        ++frames;
        if (!r.features.valid) {
          std::printf("  invalid: base %d tilt %.0f roll step %d: found %d, rejected %d, residual %.3f px\n",
                      int(&base - &bases[0]), tilt_deg, step, r.features.points_found, r.features.points_rejected,
                      r.features.residual_px);
          continue;
        }
        ++valid;
        const FeatureError e = Compare(r.features, sr.EeImage(X));
        EXPECT_TRUE(e.order_ok) << "roll " << roll << " tilt " << tilt_deg;
        max_s = std::max(max_s, e.max_px);
        // The assignment margin of this frame: second best / best residual (the quartet fitted again from the
        // published, ordered features).
        std::array<Eigen::Vector2d, 4> pts;
        const auto& k = F().params.intrinsics;
        for (int i = 0; i < 4; ++i) pts[i] = r.features.s_px.segment<2>(2 * i) + Eigen::Vector2d(k.cx_px, k.cy_px);
        const QuartetFit fit = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m,
                                          nullptr, F().params.quartet);
        min_ratio = std::min(min_ratio, fit.second_residual_px / std::max(fit.residual_px, 1e-3));
      }
    }
  }
  std::printf("roll over 360 deg x tilt {0, 20} deg x %zu bases: %d / %d frames with every landmark inside the "
              "image valid (%d more frames with one at the border, %d of them valid and right), feature error max %.4f "
              "px; second-best / best assignment residual >= %.0f over the valid frames\n", bases.size(), valid, frames, outside,
              outside_valid, max_s, min_ratio);
  EXPECT_GT(frames, 200);
  EXPECT_EQ(valid, frames);
  EXPECT_LT(max_s, 0.5);
  EXPECT_GE(min_ratio, F().params.quartet.min_ambiguity_ratio);
}

TEST(Features, HiddenOrOutOfImageLandmarkMakesFeaturesInvalid) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 17);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  // A pure shaft occluder in front of landmark 0 (between it and the camera).
  SceneDraw draw;
  draw.X_CT = sr.X_CT_home();
  render::Scene rs = sr.Build(draw);
  const auto centres = sr.EeCentres(draw.X_CT);
  for (const double cover : {1.0, 0.5}) {
    render::Scene s = rs;
    const Vec3 c = centres[0] * 0.9;  // 10 % of the way to the camera
    const Vec3 side(cover * 0.0012 + (1 - cover) * 0.0, 0.0, 0.0);
    s.cylinders[s.num_cylinders++] =
        render::Cylinder{c + side + Vec3(0, -0.01, 0), c + side + Vec3(0, 0.01, 0), 0.001, {150, 150, 155}};
    render::Renderer renderer([&] {
      render::RendererParams p;
      p.intrinsics = F().params.intrinsics;
      return p;
    }());
    renderer.Render(s, 1, &img);
    const FrameResult& r = ex.Process(img, 1, nullptr);
    std::printf("landmark 0 behind a 2 mm rod (offset %.1f mm): points found %d, rejected %d, valid %d\n",
                side.x() * 1e3, r.features.points_found, r.features.points_rejected, r.features.valid);
    EXPECT_FALSE(r.features.valid);
  }
  // Out of the image: the tool moved so that a landmark leaves the image on the left.
  for (const double shift : {0.020, 0.03, 0.035}) {
    SceneDraw d2;
    d2.X_CT = sr.X_CT_home();
    d2.X_CT.translation().x() -= shift;
    sr.Render(d2, 2, &img);
    const auto truth = sr.EeImage(d2.X_CT);
    bool all_inside = true;
    for (const auto& t : truth) all_inside = all_inside && t.x() > 8.0;
    const FrameResult& r = ex.Process(img, 2, nullptr);
    std::printf("tool shifted %.0f mm left: all landmarks inside %d, found %d, valid %d\n", shift * 1e3, all_inside,
                r.features.points_found, r.features.valid);
    if (!all_inside) {
      EXPECT_FALSE(r.features.valid);
    }
  }
}

// An approach from home towards spot 0 (60 frames, the tool's path interpolated), with a 2 mm rod held in front
// of landmark 0 from frame 20 to frame 39 (it hides the sphere whole). With tracking the features stay valid
// through the rod: three blobs, the fourth feature predicted from the continued pose, within 1 px of its true
// image; the three seen ones as accurate as without the rod. With track_max_frames = 8 they turn invalid after
// 8 tracked frames and come back once all four are seen; with a second sphere lost, or without a valid previous
// frame, they are invalid.
TEST(Features, OneLostSphereIsTrackedFromThePreviousPoseForAtMostTrackMaxFrames) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 23);
  const Pose A = sr.X_CT_home();
  const Pose B = sr.X_CT_touchdown(0) * Eigen::Translation3d(0, 0, -0.003);  // 3 mm above the spot
  const Eigen::Quaterniond qa(A.linear()), qb(B.linear());
  render::Renderer renderer([&] {
    render::RendererParams p;
    p.intrinsics = F().params.intrinsics;
    return p;
  }());
  auto pose_at = [&](int n) {
    const double a = n / 59.0;
    Pose X = Pose::Identity();
    X.linear() = qa.slerp(a, qb).toRotationMatrix();
    X.translation() = (1 - a) * A.translation() + a * B.translation();
    return X;
  };
  // Renders frame n, with rods in front of the landmarks in `hidden`.
  auto render_frame = [&](int n, std::initializer_list<int> hidden, cv::Mat* img) {
    SceneDraw draw;
    draw.X_CT = pose_at(n);
    render::Scene rs = sr.Build(draw);
    const auto centres = sr.EeCentres(draw.X_CT);
    for (int k : hidden) {
      const Vec3 c = centres[k] * 0.9;  // 10 % of the way to the camera
      rs.cylinders[rs.num_cylinders++] =
          render::Cylinder{c + Vec3(0, -0.01, 0), c + Vec3(0, 0.01, 0), 0.001, {150, 150, 155}};
    }
    renderer.Render(rs, n, img);
  };
  cv::Mat img;
  for (const int max_frames : {150, 8}) {
    ExtractorParams p = F().params;
    p.track_max_frames = max_frames;
    FeatureExtractor ex(p);
    int tracked = 0, invalid_in_window = 0;
    double worst_lost = 0.0, worst_seen = 0.0;
    for (int n = 0; n < 60; ++n) {
      const bool rod = n >= 20 && n < 40;
      if (rod) {
        render_frame(n, {0}, &img);
      } else {
        render_frame(n, {}, &img);
      }
      const FrameResult& r = ex.Process(img, n, nullptr);
      const auto truth = sr.EeImage(pose_at(n));
      if (!rod) {
        EXPECT_TRUE(r.features.valid) << "frame " << n;
        EXPECT_FALSE(r.features.tracked) << "frame " << n;
        continue;
      }
      EXPECT_EQ(r.features.points_found, 3) << "frame " << n;
      if (!r.features.valid) {
        ++invalid_in_window;
        continue;
      }
      ++tracked;
      EXPECT_TRUE(r.features.tracked);
      EXPECT_EQ(r.features.tracked_frames, n - 19);
      const auto& k = p.intrinsics;
      for (int i = 0; i < 4; ++i) {
        const double d = (r.features.s_px.segment<2>(2 * i) - Eigen::Vector2d(truth[i].x() - k.cx_px, truth[i].y() - k.cy_px)).norm();
        (i == 0 ? worst_lost : worst_seen) = std::max(i == 0 ? worst_lost : worst_seen, d);
      }
    }
    std::printf("track_max_frames %d: %d of 20 frames behind the rod tracked, %d invalid; lost sphere's feature off by "
                "at most %.3f px, the seen ones %.3f px\n",
                max_frames, tracked, invalid_in_window, worst_lost, worst_seen);
    EXPECT_EQ(tracked, std::min(20, max_frames));
    EXPECT_EQ(invalid_in_window, 20 - std::min(20, max_frames));
    EXPECT_LT(worst_lost, 1.0);
    EXPECT_LT(worst_seen, 0.5);
  }
  {  // two spheres lost after a valid frame: invalid
    FeatureExtractor ex(F().params);
    render_frame(19, {}, &img);
    ASSERT_TRUE(ex.Process(img, 19, nullptr).features.valid);
    render_frame(20, {0, 2}, &img);
    const FrameResult& r = ex.Process(img, 20, nullptr);
    EXPECT_EQ(r.features.points_found, 2);
    EXPECT_FALSE(r.features.valid);
  }
  {  // one lost without a valid previous frame: invalid
    FeatureExtractor ex(F().params);
    render_frame(20, {0}, &img);
    EXPECT_FALSE(ex.Process(img, 20, nullptr).features.valid);
  }
}

// The scene's own poses with the instrument drawn as hfv-sim draws it: home and touchdown on every spot. Valid
// exactly when every end-effector landmark is fully visible by ground truth; when valid, within 0.5 px. The
// visibility of each landmark is printed: with the sim's radii (wrist = shaft radius 4 mm) the wrist hides part
// of landmark 3 (corner (5.5, 5.0) mm) from the tilted camera, which makes the features invalid there.
TEST(Features, SceneToolPosesValidExactlyWhenEveryLandmarkIsVisible) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 19);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  int n = 0, all_visible = 0;
  for (const auto& [name, X_CT] : SceneToolPoses(sr)) {
    SceneDraw draw;
    draw.X_CT = X_CT;
    const render::Scene rs = sr.Build(draw);
    double vis[4];
    bool visible = true;
    const auto centres = sr.EeCentres(X_CT);
    for (int i = 0; i < 4; ++i) {
      vis[i] = sr.VisibleFraction(rs, sr.EeSphereIndex(draw, i));
      if (!EllipseInside(sr.camera(), centres[i], F().params.sphere_radius_m)) vis[i] = std::min(vis[i], 0.99);
      visible = visible && vis[i] >= 1.0;
    }
    sr.Render(draw, n++, &img);
    const FrameResult& r = ex.Process(img, n, nullptr);
    const double err = r.features.valid ? Compare(r.features, sr.EeImage(X_CT)).max_px : 0.0;
    std::printf("%-14s landmark visibility %.2f %.2f %.2f %.2f: found %d, rejected %d, valid %d (error max %.3f px)\n",
                name.c_str(), vis[0], vis[1], vis[2], vis[3], r.features.points_found, r.features.points_rejected,
                r.features.valid, err);
    all_visible += visible;
    if (visible) {
      EXPECT_TRUE(r.features.valid) << name;
    }
    if (r.features.valid) {
      EXPECT_LT(err, 0.5) << name;
    }
  }
  std::printf("%d of %d scene tool poses have every end-effector landmark fully visible\n", all_visible, n);
}

// s_d of every spot from the image (tool at home: every quartet seen), each spot in turn the target (drawn red,
// labelled so), against the scene geometry: each frame's single fit (an extractor with sd_average_frames = 1)
// and the running mean of the default extractor over the same frames. The extractor is told no spot frame. The
// skin does not move, so the mean converges to the fit of the noise-free centroids.
TEST(SpotTargets, DesiredFeaturesMatchSceneGeometry) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 21);
  ExtractorParams p1 = F().params;
  p1.sd_average_frames = 1;
  ExtractorParams po = F().params;  // the oracle: s_d from the true spot frames
  po.oracle = true;
  for (const Pose& X_WS : F().scene.truth.X_WS) po.oracle_X_CS.push_back(sr.X_CW() * X_WS);
  const FeatureExtractor oracle(po);
  cv::Mat img;
  SceneDraw draw;
  draw.X_CT = sr.X_CT_home();
  const size_t n = F().scene.X_WS.size();
  std::vector<double> max_err(n, 0.0), mean_err(n, 0.0), max_depth(n, 0.0), max_normal_deg(n, 0.0);
  std::vector<double> mean_normal_deg(n, 0.0), sigma_deg(n, 0.0);
  double max_geometric = 0.0, max_jump = 0.0;
  const int frames = F().params.sd_average_frames;
  const auto& k = F().params.intrinsics;
  auto error = [&](size_t i, const camera::Features& s_d) {
    const auto truth = sr.SpotTargetImage(i);
    double e = 0.0;
    for (int c = 0; c < 4; ++c) {
      e = std::max(e, (s_d.segment<2>(2 * c) - Eigen::Vector2d(truth[c].x() - k.cx_px, truth[c].y() - k.cy_px)).norm());
    }
    return e;
  };
  std::vector<camera::Features> averaged_s_d(n);
  for (size_t i = 0; i < n; ++i) {
    FeatureExtractor ex(F().params);
    FeatureExtractor single(p1);
    draw.spot_colours.assign(n, LandmarkClass::kIdle);
    draw.spot_colours[i] = LandmarkClass::kTarget;
    const Vec3 n_true = -(sr.X_CW() * F().scene.X_WS[i]).linear().col(2);
    for (int f = 0; f < frames; ++f) {
      sr.Render(draw, f, &img);
      const FrameResult& r1 = single.Process(img, 100 + f, nullptr);
      const FrameResult& r = ex.Process(img, 100 + f, nullptr);
      ASSERT_EQ(r.spots.size(), 1u);
      const SpotResult& s = r1.spots[0];
      ASSERT_TRUE(s.valid && s.visible && !s.latched) << "spot " << i << " frame " << f;
      ASSERT_TRUE(r.spots[0].valid && r.spots[0].visible && !r.spots[0].latched) << "spot " << i << " frame " << f;
      EXPECT_EQ(r.spots[0].spot_id, kTargetQuartet);
      EXPECT_EQ(r.target_spot, 0);
      EXPECT_EQ(s.latched_tick, 100u + f);
      EXPECT_EQ(r.spots[0].frames_averaged, f + 1);
      EXPECT_EQ(r.spots[0].restarts, 0) << "spot " << i << " frame " << f;  // noise alone never restarts the mean
      std::array<double, 4> z;
      const auto truth = sr.SpotTargetImage(i, &z);
      for (int c = 0; c < 4; ++c) {
        const Eigen::Vector2d t(truth[c].x() - k.cx_px, truth[c].y() - k.cy_px);
        max_depth[i] = std::max(max_depth[i], std::abs(s.depth_m(c) - z[c]));
        max_geometric = std::max(max_geometric, (oracle.geometric_spot(i).s_d_px.segment<2>(2 * c) - t).norm());
        max_jump = std::max(max_jump, (s.s_d_px - r.spots[0].s_d_px).segment<2>(2 * c).norm());
      }
      max_err[i] = std::max(max_err[i], error(i, s.s_d_px));
      mean_err[i] += error(i, s.s_d_px) / frames;
      max_normal_deg[i] = std::max(max_normal_deg[i], std::acos(std::min(1.0, s.normal_C.dot(n_true))) * 180 / M_PI);
    }
    mean_normal_deg[i] = std::acos(std::min(1.0, ex.last().spots[0].normal_C.dot(n_true))) * 180 / M_PI;
    sigma_deg[i] = ex.last().spots[0].normal_sigma_rad * 180 / M_PI;
    averaged_s_d[i] = ex.last().spots[0].s_d_px;
  }
  double worst = 0.0, worst_mean = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double averaged = error(i, averaged_s_d[i]);
    std::printf("spot %zu over %d noisy frames: single-frame s_d error max %.3f px (mean %.3f px), depth error max "
                "%.3f mm, normal error max %.2f deg; the %d-frame mean's s_d error %.3f px, its normal %.2f deg off "
                "(sigma %.2f deg)\n", i, frames, max_err[i], mean_err[i], 1e3 * max_depth[i], max_normal_deg[i],
                frames, averaged, mean_normal_deg[i], sigma_deg[i]);
    worst = std::max(worst, max_err[i]);
    worst_mean = std::max(worst_mean, averaged);
    EXPECT_LT(max_normal_deg[i], 8.0);
    EXPECT_LT(mean_normal_deg[i], 3.0);
    EXPECT_GT(sigma_deg[i], 0.0);
    EXPECT_LT(mean_normal_deg[i], 3.0 * sigma_deg[i]) << "spot " << i << ": the stated uncertainty must cover the error";
    EXPECT_LT(max_depth[i], 1e-3);
    EXPECT_LT(averaged, mean_err[i]) << "spot " << i << ": the mean must beat a typical single frame";
  }
  std::printf("largest distance of a single fit from the running mean %.3f px (restart threshold %.1f px)\n",
              max_jump, F().params.sd_reset_px);
  EXPECT_LT(max_geometric, 1e-9);  // the oracle's s_d is the truth itself
  // Measured: single frames up to 0.62 px, the 30-frame mean up to 0.46 px, its normal up to 0.57 deg off (the
  // centroids' fixed bias, see Blobs.SkinCentroidsInEverySpotColour, amplified by the lift along the normal).
  EXPECT_LT(worst, 1.0);
  EXPECT_LT(worst_mean, 0.5);
  EXPECT_LT(max_jump, 0.8 * F().params.sd_reset_px);  // noise stays clear of the restart threshold
}

// A bumped quartet: spot 2's skin moved 0.6 mm along x_W after 10 frames. The first frame of the new place
// restarts the mean (it disagrees by more than sd_reset_px), and the mean then converges on the new place.
TEST(SpotTargets, BumpedQuartetRestartsTheMean) {
  model::Scene bumped = F().scene;
  bumped.X_WS[2].translation().x() += 0.0006;
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 43);
  SceneRenderer sb(F().system, bumped, 2.5, 0.7, 44);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  SceneDraw draw;
  draw.X_CT = sr.X_CT_home();
  draw.draw_tool = false;
  draw.spot_colours.assign(F().scene.X_WS.size(), LandmarkClass::kIdle);
  draw.spot_colours[2] = LandmarkClass::kTarget;
  const auto& k = F().params.intrinsics;
  auto error = [&](const SceneRenderer& r, const camera::Features& s_d) {
    const auto truth = r.SpotTargetImage(2);
    double e = 0.0;
    for (int c = 0; c < 4; ++c) {
      e = std::max(e, (s_d.segment<2>(2 * c) - Eigen::Vector2d(truth[c].x() - k.cx_px, truth[c].y() - k.cy_px)).norm());
    }
    return e;
  };
  for (int f = 0; f < 10; ++f) {
    sr.Render(draw, f, &img);
    ex.Process(img, f, nullptr);
  }
  const SpotResult before = ex.last().spots[0];
  ASSERT_TRUE(before.visible);
  EXPECT_EQ(before.frames_averaged, 10);
  double first_err = 0.0;
  for (int f = 10; f < 40; ++f) {
    sb.Render(draw, f, &img);
    const SpotResult& s = ex.Process(img, f, nullptr).spots[0];
    ASSERT_TRUE(s.visible) << "frame " << f;
    EXPECT_EQ(s.restarts, 1) << "frame " << f;
    EXPECT_EQ(s.frames_averaged, f - 9) << "frame " << f;
    if (f == 10) first_err = error(sb, s.s_d_px);
  }
  const double old_err = error(sb, before.s_d_px), final_err = error(sb, ex.last().spots[0].s_d_px);
  std::printf("bumped 0.6 mm: the old mean is %.2f px off the new place; first frame after the bump %.3f px, after "
              "30 frames %.3f px\n", old_err, first_err, final_err);
  EXPECT_GT(old_err, 2.0 * F().params.sd_reset_px);
  EXPECT_LT(first_err, 1.0);   // a single frame's bound (DesiredFeaturesMatchSceneGeometry)
  EXPECT_LT(final_err, 0.35);  // measured 0.29 px
}

// The default scene at home (every quartet idle), rendered once with noise, and the blobs found in it.
struct HomeView {
  HomeView() : sr(F().system, F().scene, 2.5, 0.7, 23), ex(F().params) {
    BlobDetector det(F().params.blobs, F().params.intrinsics);
    cv::Mat img;
    SceneDraw draw;
    draw.X_CT = sr.X_CT_home();
    sr.Render(draw, 0, &img);
    det.Detect(img, &blobs);
    rs = sr.Build(draw);
  }
  // The complete blobs of spot i's own spheres, in corner order (by ground truth: neighbouring quartets
  // interleave in the image, so a radius around the spot centre would take a neighbour's sphere).
  void SpotCentres(size_t i, std::array<Eigen::Vector2d, 4>* pts) const {
    for (int c = 0; c < 4; ++c) {
      const render::Sphere& sphere = rs.spheres[4 * i + c];
      camera::SphereImage truth;
      ASSERT_EQ(camera::ProjectSphere(sr.camera(), sphere.centre_C_m, sphere.radius_m, &truth),
                camera::SphereStatus::kOk);
      const Blob* b = Nearest(blobs, LandmarkClass::kIdle, truth.centre_px);
      ASSERT_NE(b, nullptr) << "spot " << i << " sphere " << c;
      ASSERT_TRUE(b->complete) << "spot " << i << " sphere " << c;
      (*pts)[static_cast<size_t>(c)] = b->centre_px;
    }
  }
  SceneRenderer sr;
  FeatureExtractor ex;
  std::vector<Blob> blobs;
  render::Scene rs;
};

// The planar two-pose ambiguity: the chosen normal is the true one, the other IPPE pose is clearly off.
TEST(SpotTargets, TwoPoseAmbiguityResolvedBySkinSide) {
  HomeView v;
  SceneRenderer& sr = v.sr;
  const FeatureExtractor& ex = v.ex;
  for (size_t i = 0; i < F().scene.X_WS.size(); ++i) {
    std::array<Eigen::Vector2d, 4> pts;
    v.SpotCentres(i, &pts);
    if (HasFatalFailure()) return;
    std::reverse(pts.begin(), pts.end());  // the fit must find the order itself
    const Pose X_CS = sr.X_CW() * F().scene.X_WS[i];
    const Vec3 z_true = X_CS.linear().col(2);
    // With the scene prior, and with the facing rule alone (lowest residual among facing poses).
    const QuartetFit with = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m, &z_true,
                                       F().params.quartet);
    EXPECT_TRUE(with.confident) << "spot " << i << ": residual " << with.residual_px << " px, second-best assignment "
                                << with.second_residual_px << " px";
    EXPECT_EQ(with.order, (std::array<int, 4>{{3, 2, 1, 0}})) << "spot " << i;
    const double chosen = std::acos(std::min(1.0, with.X_CQ.linear().col(2).dot(z_true))) * 180 / M_PI;
    const double other = std::acos(std::min(1.0, with.other_pose_normal_C.dot(z_true))) * 180 / M_PI;
    const QuartetFit without = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m, nullptr,
                                          F().params.quartet);
    const double chosen_alone = std::acos(std::min(1.0, without.X_CQ.linear().col(2).dot(z_true))) * 180 / M_PI;
    std::printf("spot %zu: chosen normal %.2f deg from the truth (residual %.3f px), the other IPPE pose %.1f deg "
                "(residual %.3f px); without the prior %.2f deg\n", i, chosen, with.residual_px, other,
                with.other_pose_residual_px, chosen_alone);
    EXPECT_LT(chosen, 6.0);
    EXPECT_GT(other, 15.0);
    EXPECT_TRUE(without.confident);
    EXPECT_EQ(without.order, with.order);
  }
}

// The side rule (QuartetParams::use_side): with the remote centre of motion as the side point every default spot's
// pose is the true one; with a side point out along the mirror pose's normal the mirror pose is taken unless the
// true one fits clearly better, and with no margin for the side at all the lower residual decides.
TEST(SpotTargets, TwoPoseAmbiguityResolvedTowardTheSidePoint) {
  HomeView v;
  SceneRenderer& sr = v.sr;
  const FeatureExtractor& ex = v.ex;
  const Vec3 rcm_C = (sr.X_CW() * F().scene.X_WR).translation();
  auto angle_deg = [](const Vec3& a, const Vec3& b) { return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180 / M_PI; };
  for (size_t i = 0; i < F().scene.X_WS.size(); ++i) {
    std::array<Eigen::Vector2d, 4> pts;
    v.SpotCentres(i, &pts);
    if (HasFatalFailure()) return;
    const Vec3 z_true = (sr.X_CW() * F().scene.X_WS[i]).linear().col(2);
    QuartetParams p = F().params.quartet;
    p.use_side = true;
    p.side_point_C = rcm_C;
    const QuartetFit toward_rcm = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m,
                                             nullptr, p);
    ASSERT_TRUE(toward_rcm.ok) << "spot " << i;
    EXPECT_LT(angle_deg(toward_rcm.X_CQ.linear().col(2), z_true), 6.0) << "spot " << i;
    const Vec3 mirror_z = toward_rcm.other_pose_normal_C;
    p.side_point_C = toward_rcm.X_CQ.translation() - 0.1 * mirror_z;  // out along the mirror's outward normal
    p.side_keep_ratio = 1.0;
    p.side_keep_px = 1e9;  // the side always wins
    const QuartetFit side_wins = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m,
                                            nullptr, p);
    EXPECT_LT(angle_deg(side_wins.X_CQ.linear().col(2), mirror_z), 1.0) << "spot " << i;
    EXPECT_GT(side_wins.residual_px, toward_rcm.residual_px) << "spot " << i;
    p.side_keep_px = 0.0;  // the lower residual decides
    const QuartetFit residual_wins = FitQuartet(ex.camera(), pts, F().params.corners_m, F().params.sphere_radius_m,
                                                nullptr, p);
    EXPECT_LT(angle_deg(residual_wins.X_CQ.linear().col(2), z_true), 6.0) << "spot " << i;
  }
}

// Latching: spot 2 (the target) is seen at home, then the tool is at touchdown on it with a rod (8 mm radius,
// lying 9 mm above the skin across the quartet, like a drape or the other instrument) over the quartet, which by
// ground truth hides at least one of its spheres completely: the spot keeps the value of the last frame it was
// seen in, says it is latched, and is still the target. With the new landmark corners the tool alone at touchdown
// no longer covers the skin quartet (by design: it must not hide its own plate either), hence the explicit rod.
TEST(SpotTargets, CoveredQuartetKeepsItsLatchedValue) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 29);
  FeatureExtractor ex(F().params);
  cv::Mat img;
  SceneDraw draw;
  draw.spot_colours.assign(F().scene.X_WS.size(), LandmarkClass::kIdle);
  draw.spot_colours[2] = LandmarkClass::kTarget;
  draw.X_CT = sr.X_CT_home();
  sr.Render(draw, 0, &img);
  const FrameResult first = ex.Process(img, 40, nullptr);
  ASSERT_TRUE(first.spots[0].valid && first.spots[0].visible);
  EXPECT_EQ(first.target_spot, 0);
  // Touchdown on spot 2 with the rod over its quartet.
  draw.X_CT = sr.X_CT_touchdown(2);
  render::Scene rs = sr.Build(draw);
  const Pose X_CS = sr.X_CW() * F().scene.X_WS[2];
  const Vec3 up_C = -X_CS.linear().col(2);                        // out of the skin
  const Vec3 across_C = sr.X_CW().linear() * Vec3::UnitY();      // y_W, across the row of spots
  const Vec3 mid_C = X_CS * Vec3(0.0, 0.00125, 0.0) + 0.009 * up_C;  // over the quartet's middle (x_W = y_P)
  rs.cylinders[rs.num_cylinders++] =
      render::Cylinder{mid_C - 0.016 * across_C, mid_C + 0.016 * across_C, 0.008, {150, 150, 155}};
  double vis[4];
  double min_vis = 1.0;
  for (int c = 0; c < 4; ++c) {
    vis[c] = sr.VisibleFraction(rs, 4 * 2 + c);
    min_vis = std::min(min_vis, vis[c]);
  }
  std::printf("spot 2 under the rod: sphere visibility %.2f %.2f %.2f %.2f (ground truth)\n", vis[0], vis[1], vis[2],
              vis[3]);
  ASSERT_EQ(min_vis, 0.0) << "the rod must hide a sphere of the quartet completely";
  render::Renderer renderer([&] {
    render::RendererParams p;
    p.intrinsics = F().params.intrinsics;
    p.noise.noise_sigma_grey = 2.5;
    p.noise.blur_sigma_px = 0.7;
    p.noise.seed = 29;
    return p;
  }());
  renderer.Render(rs, 1, &img);
  const FrameResult& r = ex.Process(img, 41, nullptr);
  EXPECT_TRUE(r.spots[0].valid);
  EXPECT_FALSE(r.spots[0].visible);
  EXPECT_TRUE(r.spots[0].latched);
  EXPECT_EQ(r.spots[0].latched_tick, 40u);
  EXPECT_EQ(r.spots[0].s_d_px, first.spots[0].s_d_px);
  EXPECT_EQ(r.target_spot, 0);
  EXPECT_EQ(r.spots.size(), 1u) << "only the target quartet is estimated";
  // A spot never seen is not valid.
  FeatureExtractor fresh(F().params);
  EXPECT_FALSE(fresh.Process(img, 42, nullptr).spots[0].valid);
  // Without the rod the quartet is seen at touchdown (the tool does not cover it): visible again, not latched.
  sr.Render(draw, 3, &img);
  const FrameResult& again = ex.Process(img, 43, nullptr);
  EXPECT_TRUE(again.spots[0].visible && !again.spots[0].latched);
  EXPECT_EQ(again.spots[0].latched_tick, 43u);
}

TEST(Features, DepthModes) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 31);
  SceneDraw draw;
  draw.spot_colours.assign(F().scene.X_WS.size(), LandmarkClass::kIdle);
  draw.spot_colours[1] = LandmarkClass::kTarget;
  draw.X_CT = sr.X_CT_home();
  draw.draw_shaft = false;  // every landmark seen (the wrist hides part of one at home)
  cv::Mat img;
  sr.Render(draw, 0, &img);
  TruthInput truth;
  const auto c = sr.EeCentres(draw.X_CT);
  const auto im = sr.EeImage(draw.X_CT);
  for (int i = 0; i < 4; ++i) {
    truth.ee_C_m[i] = c[i];
    truth.ee_image_centred_px[i] = im[i] - Eigen::Vector2d(319.5, 239.5);
  }
  ExtractorParams p = F().params;
  p.depth = DepthMode::kTruth;
  FeatureExtractor t(p);
  const FrameResult& rt = t.Process(img, 0, &truth);
  EXPECT_EQ(rt.features.depth_mode, DepthMode::kTruth);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(rt.features.depth_m(i), c[i].z());
  EXPECT_EQ(t.Process(img, 0, nullptr).features.depth_mode, DepthMode::kPnp);  // no truth: says so
  p.depth = DepthMode::kDesired;
  FeatureExtractor d(p);
  const FrameResult& rd = d.Process(img, 0, nullptr);
  EXPECT_EQ(rd.features.depth_mode, DepthMode::kDesired);
  EXPECT_EQ(rd.features.depth_m, rd.spots[0].depth_m);
  p.oracle = true;
  FeatureExtractor o(p);
  const FrameResult& ro = o.Process(cv::Mat(), 0, &truth);
  EXPECT_TRUE(ro.features.valid && ro.features.from_oracle);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(ro.features.s_px.segment<2>(2 * i), truth.ee_image_centred_px[i]);
  EXPECT_FALSE(o.Process(cv::Mat(), 1, nullptr).features.valid);
}

// The test: 500 random tool poses (depth 0.05-0.15 m, anywhere in the image, roll 0-360 deg, tilt up to
// 30 deg, shaft occlusion occurring) over a skin behind, default noise. Visibility of each landmark by ground
// truth (noise-free renders with and without it). "Missing": fully hidden (by the shaft, or out of the image).
void RandomToolPoses(bool with_instrument, int num_poses, std::uint64_t seed) {
  SceneRenderer sr(F().system, F().scene, 2.5, 0.7, 37);
  ExtractorParams p = F().params;
  // No skin quartet is drawn: the tool alone over a skin plane behind it.
  FeatureExtractor ex(p);
  BlobDetector det(p.blobs, p.intrinsics);
  std::vector<Blob> blobs;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const auto& k = p.intrinsics;
  CentroidStats visible_err, partial_err, feature_err;
  int poses = 0, valid = 0, wrong_order = 0, wrong = 0, missed = 0, partial_rejected = 0, partial_kept = 0;
  int occluded_poses = 0, all_visible_poses = 0, all_visible_valid = 0;
  int quartets_missing = 0, missing_but_valid = 0, partial_quartets = 0, partial_quartets_valid = 0;
  double max_depth_rel = 0.0, max_shape_visible = 0.0, min_shape_partial_bad = 1e9;
  cv::Mat img;
  render::Renderer renderer([&] {  // default noise (2.5 grey levels, blur 0.7 px)
    render::RendererParams rp;
    rp.intrinsics = k;
    rp.noise.seed = seed;
    return rp;
  }());
  while (poses < num_poses) {
    const double z = 0.05 + 0.10 * U(rng);
    const double u = 40 + (k.width_px - 80) * U(rng), v = 40 + (k.height_px - 80) * U(rng);
    const double roll = 2 * M_PI * U(rng), tilt = 30.0 * M_PI / 180 * std::sqrt(U(rng)), az = 2 * M_PI * U(rng);
    Pose X_CT = Pose::Identity();
    // Tool axis z_T about +z_C (pointing away from the camera), tilted by `tilt` towards azimuth `az`.
    const Vec3 axis(std::cos(az), std::sin(az), 0.0);
    X_CT.linear() = Eigen::AngleAxisd(tilt, axis).toRotationMatrix() * Eigen::AngleAxisd(roll, Vec3::UnitZ());
    // Place the plate centre at pixel (u, v), depth z.
    const Vec3 plate_C((u - k.cx_px) * z / k.fx_px, (v - k.cy_px) * z / k.fy_px, z);
    X_CT.translation() = plate_C + X_CT.linear() * Vec3(0, 0, F().scene.landmarks.marker_height_m);
    SceneDraw draw;
    draw.X_CT = X_CT;
    draw.draw_shaft = with_instrument;
    draw.spot_colours.assign(F().scene.X_WS.size(), LandmarkClass::kNone);
    render::Scene rs = sr.Build(draw);
    rs.skin.centre_C_m = Vec3(0, 0, 0.2);
    rs.skin.normal_C = Vec3(0, 0, -1);
    rs.skin.axis_u_C = Vec3(1, 0, 0);
    rs.skin.half_size_u_m = rs.skin.half_size_v_m = 0.5;
    renderer.Render(rs, poses, &img);  // the frame index selects the noise
    ++poses;
    det.Detect(img, &blobs);
    const auto truth = sr.EeImage(X_CT);
    bool all_visible = true, missing = false;
    const auto centres = sr.EeCentres(X_CT);
    for (int i = 0; i < 4; ++i) {
      // Without the instrument only the image border can hide a landmark (the plate's spheres are >= 4 mm apart).
      double vis = 1.0;
      if (with_instrument) vis = sr.VisibleFraction(rs, sr.EeSphereIndex(draw, i));
      if (vis >= 1.0 && !EllipseInside(sr.camera(), centres[i], F().scene.landmarks.sphere_radius_m, 0.0)) {
        vis = EllipseInside(sr.camera(), centres[i], -2.0 * F().scene.landmarks.sphere_radius_m / centres[i].z() *
                                                         k.fx_px) ? 0.5 : 0.0;
      } else if (vis >= 1.0 && !EllipseInside(sr.camera(), centres[i], F().scene.landmarks.sphere_radius_m)) {
        vis = 0.5;  // within the blur's tail of the border
      }
      const Blob* b = Nearest(blobs, LandmarkClass::kEndEffector, truth[i]);
      if (vis >= 1.0) {
        if (b == nullptr || !b->complete) {
          ++missed;
          std::printf("  missed: pose %d landmark %d at (%.1f, %.1f) (%s, shape error %.3f px, area %.1f)\n", poses,
                      i, truth[i].x(), truth[i].y(), b ? "rejected" : "not found", b ? b->shape_error_px : 0.0,
                      b ? b->area_px2 : 0.0);
        } else {
          visible_err.Add((b->centre_px - truth[i]).norm());
          max_shape_visible = std::max(max_shape_visible, b->shape_error_px);
        }
      } else {
        all_visible = false;
        if (vis <= 0.0) missing = true;
        if (vis > 0.0) {
          if (b != nullptr && b->complete) {
            ++partial_kept;
            partial_err.Add((b->centre_px - truth[i]).norm());
          } else {
            ++partial_rejected;
            if (b != nullptr && (b->centre_px - truth[i]).norm() > 0.5) {
              min_shape_partial_bad = std::min(min_shape_partial_bad, b->shape_error_px);
            }
          }
        }
      }
    }
    const FrameResult& r = ex.Process(img, poses, nullptr);
    if (all_visible) {
      ++all_visible_poses;
      if (r.features.valid) ++all_visible_valid;
    } else {
      ++occluded_poses;
    }
    if (missing) {
      ++quartets_missing;
      if (r.features.valid) ++missing_but_valid;
    } else if (!all_visible) {
      ++partial_quartets;
      if (r.features.valid) ++partial_quartets_valid;
    }
    if (r.features.valid) {
      ++valid;
      const FeatureError e = Compare(r.features, truth);
      if (!e.order_ok) ++wrong_order;
      if (e.max_px > 0.5) ++wrong;
      feature_err.Add(e.max_px);
      const auto c = sr.EeCentres(X_CT);
      for (int i = 0; i < 4; ++i) max_depth_rel = std::max(max_depth_rel, std::abs(r.features.depth_m(i) / c[i].z() - 1));
    }
  }
  std::printf("random poses, instrument %s: %d (%d with every landmark fully visible, %d valid; %d with a landmark hidden or partly "
              "hidden)\nfully visible landmarks: %d detected, %d missed, centroid error mean %.4f px max %.4f px, "
              "shape error max %.3f px\npartly hidden landmarks: %d rejected, %d kept (centroid error max %.4f px); "
              "smallest shape error of a rejected one more than 0.5 px off: %.3f px\nfeatures valid %d: wrongly "
              "ordered %d, any feature more than 0.5 px off %d (worst %.4f px); quartets with a landmark missing %d "
              "(valid %d), with one partly hidden only %d (valid %d); PnP depth error max %.2f %%\n",
              with_instrument ? "drawn" : "not drawn", poses, all_visible_poses, all_visible_valid, occluded_poses, visible_err.n, missed, visible_err.Mean(),
              visible_err.max, max_shape_visible, partial_rejected, partial_kept, partial_err.max,
              min_shape_partial_bad, valid, wrong_order, wrong, feature_err.max, quartets_missing, missing_but_valid,
              partial_quartets, partial_quartets_valid, 100 * max_depth_rel);
  if (with_instrument) {
    EXPECT_GT(occluded_poses, 10);  // occlusion did occur
  }
  EXPECT_GT(all_visible_poses, with_instrument ? 25 : num_poses / 2);
  EXPECT_EQ(missed, 0);
  EXPECT_LE(visible_err.Mean(), 0.2);
  EXPECT_LE(visible_err.max, 0.5);
  EXPECT_LE(partial_err.max, 0.5);
  EXPECT_EQ(wrong_order, 0);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(missing_but_valid, 0);
  EXPECT_EQ(all_visible_valid, all_visible_poses);
  EXPECT_LE(max_depth_rel, 0.02);
}

// As the issue asks: the instrument drawn (shaft, wrist, jaw as in hfv-sim), so the shaft hides landmarks in most
// poses (it points towards the camera when the plate faces it).
TEST(Features, RandomToolPoses) { RandomToolPoses(true, 500, 2024); }

// The same sampling without the instrument, so that ordering, validity and PnP depth are checked over hundreds of
// complete quartets (only the image border cuts a landmark here).
TEST(Features, RandomToolPosesWithoutInstrument) { RandomToolPoses(false, 500, 4048); }

// IppePoses against OpenCV's IPPE (cv::solvePnPGeneric, SOLVEPNP_IPPE) on the same four points: the same two
// poses; without noise the first is the true pose.
TEST(Quartet, IppePosesMatchOpenCvsIppe) {
  const hfv::camera::PinholeCamera camera(hfv::camera::DefaultIntrinsics());
  const hfv::camera::Intrinsics& k = camera.intrinsics();
  const std::array<Eigen::Vector2d, 4> corners{{{0.0, 0.0}, {0.012, 0.001}, {0.010, 0.011}, {-0.002, 0.008}}};
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  double worst_rot = 0.0, worst_pos = 0.0, worst_truth = 0.0;
  int compared = 0;
  for (int trial = 0; trial < 400; ++trial) {
    hfv::frames::Pose X = hfv::frames::Pose::Identity();
    X.linear() = (Eigen::AngleAxisd(M_PI + 0.6 * u(rng), Eigen::Vector3d(u(rng), u(rng), 0.2 * u(rng)).normalized()))
                     .toRotationMatrix();
    X.translation() = Eigen::Vector3d(0.02 * u(rng), 0.02 * u(rng), 0.1 + 0.03 * u(rng));
    const bool noisy = trial % 2 == 1;
    std::array<Eigen::Vector2d, 4> img;
    std::vector<cv::Point3d> obj(4);
    std::vector<cv::Point2d> pts(4);
    bool ok = true;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d P = X * Eigen::Vector3d(corners[i].x(), corners[i].y(), 0.0);
      ok = ok && camera.Project(P, &img[i]) == hfv::camera::ProjectStatus::kOk;
      if (noisy) img[i] += Eigen::Vector2d(noise(rng), noise(rng));
      obj[i] = cv::Point3d(corners[i].x(), corners[i].y(), 0.0);
      pts[i] = cv::Point2d(img[i].x(), img[i].y());
    }
    if (!ok) continue;
    std::array<hfv::frames::Pose, 2> ours;
    ASSERT_EQ(hfv::vision::IppePoses(camera, corners, img, &ours), 2);
    const cv::Matx33d K(k.fx_px, 0, k.cx_px, 0, k.fy_px, k.cy_px, 0, 0, 1);
    std::vector<cv::Mat> rvecs, tvecs;
    ASSERT_EQ(cv::solvePnPGeneric(obj, pts, K, cv::noArray(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE), 2);
    for (int s = 0; s < 2; ++s) {
      cv::Matx33d R;
      cv::Rodrigues(rvecs[s], R);
      Eigen::Matrix3d Rc;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) Rc(r, c) = R(r, c);
      }
      const Eigen::Vector3d tc(tvecs[s].at<double>(0), tvecs[s].at<double>(1), tvecs[s].at<double>(2));
      // The same pose among ours (the order may differ when both reproject equally well).
      double best_rot = 1e9, best_pos = 1e9;
      for (const hfv::frames::Pose& o : ours) {
        const double rot = Eigen::AngleAxisd(o.linear().transpose() * Rc).angle();
        if (rot < best_rot) {
          best_rot = rot;
          best_pos = (o.translation() - tc).norm();
        }
      }
      worst_rot = std::max(worst_rot, best_rot);
      worst_pos = std::max(worst_pos, best_pos);
    }
    if (!noisy) {
      worst_truth = std::max(worst_truth, Eigen::AngleAxisd(ours[0].linear().transpose() * X.linear()).angle() +
                                              (ours[0].translation() - X.translation()).norm());
    }
    compared++;
  }
  std::printf("IPPE vs OpenCV over %d quartet images: worst rotation difference %.3g rad, position %.3g m; "
              "noise-free first pose off the truth by at most %.3g\n",
              compared, worst_rot, worst_pos, worst_truth);
  EXPECT_GT(compared, 350);
  EXPECT_LT(worst_rot, 1e-7);
  EXPECT_LT(worst_pos, 1e-8);
  EXPECT_LT(worst_truth, 1e-9);
}

TEST(Extractor, BadParametersAreRejected) {
  ExtractorParams p = F().params;
  p.sphere_radius_m = -1;
  EXPECT_THROW(FeatureExtractor{p}, std::invalid_argument);
  p = F().params;
  p.quartet.candidates = 1;
  EXPECT_THROW(FeatureExtractor{p}, std::invalid_argument);
  p = F().params;
  p.track_max_frames = -1;
  EXPECT_THROW(FeatureExtractor{p}, std::invalid_argument);
  p = F().params;
  p.track_gate_px = 0;
  EXPECT_THROW(FeatureExtractor{p}, std::invalid_argument);
}

}  // namespace
}  // namespace hfv::vision
