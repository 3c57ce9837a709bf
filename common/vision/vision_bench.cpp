// Extraction time per 640x480 frame of the default scene (tool at touchdown on spot 1, default noise),
// against a baseline measured in the same run on the same image: one cv::threshold + cv::findContours (+ moments)
// pass on a single channel, the plainest blob finder. Prints the ratio. Label `bench` (not in the default run).
#include <benchmark/benchmark.h>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <vector>

#include "config/system_config.hpp"
#include "model/extractor_params.hpp"
#include "model/model.hpp"
#include "vision/blobs.hpp"
#include "vision/extractor.hpp"
#include "vision/testing/scene_render.hpp"

namespace {

using namespace hfv;

struct Setup {
  config::System system = config::LoadSystemConfig("configs/default.pbtxt");
  model::Scene scene{system};
  vision::ExtractorParams params = model::MakeExtractorParams(system, scene);
  cv::Mat image;
  Setup() {
    vision::testing::SceneRenderer sr(system, scene, 2.5, 0.7, 3);
    vision::testing::SceneDraw draw;
    draw.X_CT = sr.X_CT_touchdown(1);  // every end-effector landmark seen (at home the wrist hides part of one)
    sr.Render(draw, 0, &image);
  }
};
Setup& S() {
  static Setup s;
  return s;
}

double g_baseline_ns = 0, g_detect_ns = 0, g_extract_ns = 0;

void BM_BaselineThresholdContours(benchmark::State& state) {
  cv::Mat channel, mask;
  std::vector<std::vector<cv::Point>> contours;
  for (auto _ : state) {
    cv::extractChannel(S().image, channel, 2);  // blue
    cv::threshold(channel, mask, 200, 255, cv::THRESH_BINARY);
    cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    double sx = 0;
    for (const auto& c : contours) sx += cv::moments(c).m10;
    benchmark::DoNotOptimize(sx);
  }
}

void BM_DetectBlobs(benchmark::State& state) {
  vision::BlobDetector det(S().params.blobs, S().params.intrinsics);
  std::vector<vision::Blob> blobs;
  for (auto _ : state) {
    const auto st = det.Detect(S().image, &blobs);
    benchmark::DoNotOptimize(st.blobs);
  }
}

void BM_ExtractFrame(benchmark::State& state) {
  vision::FeatureExtractor ex(S().params);
  std::uint64_t tick = 0;
  for (auto _ : state) {
    const auto& r = ex.Process(S().image, tick++, nullptr);
    if (!r.features.valid) state.SkipWithError("features invalid");
    benchmark::DoNotOptimize(r.features.s_px(0));
  }
}

BENCHMARK(BM_BaselineThresholdContours)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DetectBlobs)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ExtractFrame)->Unit(benchmark::kMicrosecond);

// Collects the per-iteration real times to print the ratios after the run.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      const double ns = r.GetAdjustedRealTime() * (r.time_unit == benchmark::kMicrosecond ? 1e3 : 1.0);
      const std::string name = r.benchmark_name();
      if (name.find("Baseline") != std::string::npos) g_baseline_ns = ns;
      if (name.find("DetectBlobs") != std::string::npos) g_detect_ns = ns;
      if (name.find("ExtractFrame") != std::string::npos) g_extract_ns = ns;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  if (g_baseline_ns > 0) {
    std::printf("\nper 640x480 frame: baseline threshold+findContours %.1f us; blob detection %.1f us (%.2fx the "
                "baseline); full extraction (blobs, quartets, PnP, s_d) %.1f us (%.2fx the baseline); target <= "
                "1000 us\n", g_baseline_ns / 1e3, g_detect_ns / 1e3, g_detect_ns / g_baseline_ns, g_extract_ns / 1e3,
                g_extract_ns / g_baseline_ns);
  }
  benchmark::Shutdown();
  return 0;
}
