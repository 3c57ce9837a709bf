#include "sim/frame_pipeline.hpp"

#include <opencv2/core.hpp>

#include "dds/header.hpp"
#include "service/log.hpp"
#include "service/service.hpp"

namespace hfv::sim {
namespace {

namespace msg = hfv::msg;

render::RendererParams MakeRendererParams(const config::System& s, const model::Scene& scene) {
  render::RendererParams r;
  r.intrinsics = scene.intrinsics;
  r.noise.noise_sigma_grey = s.camera().noise_sigma_grey();
  r.noise.blur_sigma_px = s.camera().blur_sigma_px();
  r.noise.seed = s.sim().random_seed();
  return r;
}

}  // namespace

std::array<frames::Pose, kinematics::kMaxJoints> BulletLinkFrames(const World& world) {
  std::array<frames::Pose, kinematics::kMaxJoints> X_WL{};
  for (int i = 0; i < world.Model().NumJoints(); ++i) X_WL[i] = world.BulletLinkFrame_W(i);
  return X_WL;
}

ImageJob MakeImageJob(const World& world, const frames::Pose& X_WC, std::uint64_t tick, std::int64_t stamp,
                      bool from_tick_record, const SpotStatus& spot_status) {
  ImageJob job;
  job.tick = tick;
  job.stamp = stamp;
  job.t_s = world.Time_s();
  job.X_WL = from_tick_record ? world.LastTick().X_WL : BulletLinkFrames(world);
  job.X_WT = world.LastStep().X_WT;
  job.X_WC = X_WC;
  job.spot_status = spot_status;
  return job;
}

FramePipeline::FramePipeline(const config::System& system, const model::Scene& scene, const SceneView& view,
                             hfv::dds::Writer<msg::CameraImagePubSubType>& writer)
    : view_(view),
      writer_(writer),
      renderer_(MakeRendererParams(system, scene)),
      width_(static_cast<int>(system.camera().width_px())),
      height_(static_cast<int>(system.camera().height_px())),
      spot_count_(static_cast<int>(scene.truth.X_WS.size())),
      fallback_image_(std::make_unique<msg::CameraImage>()) {
  for (const config::Occlusion& o : system.sim().inject_occlusion()) {
    OcclusionWindow w;
    w.start_s = o.start_s();
    w.end_s = o.start_s() + o.duration_s();
    for (uint32_t i : o.landmark()) w.mask |= 1u << i;
    occlusions_.push_back(w);
  }
}

FramePipeline::~FramePipeline() { StopThread(); }

void FramePipeline::WarmUp(const ImageJob& job) {
  view_.Compose(job.X_WC, job.X_WL, job.X_WT, job.spot_status.data(), spot_count_, &render_scene_);
  cv::Mat scratch(height_, width_, CV_8UC3, fallback_image_->data().data(), static_cast<size_t>(3 * width_));
  renderer_.Render(render_scene_, 0, &scratch);
}

void FramePipeline::Publish(const ImageJob& job) {
  stamps_[job.tick % stamps_.size()] = Stamp{job.tick, job.stamp};
  if (!thread_.joinable()) {
    RenderAndPublish(job);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (job_pending_) frames_replaced_++;
    job_ = job;
    job_pending_ = true;
  }
  cv_.notify_one();
}

void FramePipeline::StartThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = false;
  }
  thread_ = std::thread([this] { RenderLoop(); });
  // The frame's path comes before the tick's other samples (service::ServiceInfo::rt_priority_raise): both render
  // threads one priority above the physics thread (in SCHED_FIFO only; at normal priority nothing changes).
  hfv::service::RaiseFifoPriority(thread_.native_handle(), hfv::service::kImagePathRaise);
  hfv::service::RaiseFifoPriority(renderer_.worker_handle(), hfv::service::kImagePathRaise);
}

void FramePipeline::StopThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_one();
  if (thread_.joinable()) thread_.join();
}

std::int64_t FramePipeline::StampOf(std::uint64_t tick) const {
  const Stamp& s = stamps_[tick % stamps_.size()];
  return s.tick == tick ? s.stamp_ns : -1;
}

void FramePipeline::RenderLoop() {
  for (;;) {
    ImageJob job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return job_pending_ || stop_; });
      if (stop_) return;
      job = job_;
      job_pending_ = false;
    }
    RenderAndPublish(job);
  }
}

void FramePipeline::RenderAndPublish(const ImageJob& job) {
  // Injected occlusions (sim.inject_occlusion): the end-effector landmarks hidden at this image's sim time.
  uint32_t hidden = 0;
  for (const OcclusionWindow& w : occlusions_) {
    if (job.t_s >= w.start_s - 1e-9 && job.t_s < w.end_s - 1e-9) hidden |= w.mask;
  }
  if (hidden != occluded_mask_) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn,
                       "hfv-sim: tick %llu (%.3f s): end-effector landmarks hidden by an injected occlusion: "
                       "mask 0x%x (was 0x%x)\n",
                       static_cast<unsigned long long>(job.tick), job.t_s, hidden, occluded_mask_);
    occluded_mask_ = hidden;
  }
  view_.Compose(job.X_WC, job.X_WL, job.X_WT, job.spot_status.data(), spot_count_, &render_scene_, hidden);
  const int w = width_, h = height_;
  const uint64_t frame_index = job.tick;
  images_++;
  writer_.WriteLoaned(
      [&](msg::CameraImage& img) {
        hfv::dds::Stamp(img, job.tick, job.stamp, "C");
        img.width(static_cast<uint32_t>(w));
        img.height(static_cast<uint32_t>(h));
        img.step(static_cast<uint32_t>(3 * w));
        img.encoding(msg::ENCODING_RGB8);
        cv::Mat view(h, w, CV_8UC3, img.data().data(), static_cast<size_t>(3 * w));
        renderer_.Render(render_scene_, frame_index, &view);
      },
      *fallback_image_);
}

}  // namespace hfv::sim
