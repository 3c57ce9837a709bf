// hfv-sim's endoscope frames: what one image shows (ImageJob, taken from the World on the physics thread), its
// composition (SceneView), the injected occlusions (sim.inject_occlusion), its rendering into a sample loaned from
// the ECM/image_raw writer, and, in realtime, the render thread that keeps the 1 kHz physics loop from waiting
// for a frame.
//
// Threads: MakeImageJob and Publish are called on the physics thread; with the render thread running
// (StartThread), the frame is composed, rendered and sent on that thread, one pending job at most (the newest).
// Real-time safety: the constructor allocates and may throw std::invalid_argument (renderer parameters);
// StartThread starts a thread; MakeImageJob, Publish and the render path allocate nothing of ours (an occlusion
// change's log line aside) and never throw.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "config/config.hpp"
#include "dds/endpoint.hpp"
#include "frames/frames.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/model.hpp"
#include "render/render.hpp"
#include "sim/scene_view.hpp"
#include "sim/world.hpp"

namespace hfv::sim {

/// Per spot, its SPOT_* status (idl/hfv.idl) as the supervisor last published it.
using SpotStatus = std::array<std::uint32_t, hfv::msg::kMaxSpots>;

/// What one frame shows: the image of tick `tick`, stamped `stamp` [ns], at sim time t_s.
struct ImageJob {
  std::uint64_t tick = 0;
  std::int64_t stamp = 0;
  double t_s = 0.0;
  std::array<frames::Pose, kinematics::kMaxJoints> X_WL{};  ///< link frames L_i in W (entries >= N unused)
  frames::Pose X_WT = frames::Pose::Identity();
  frames::Pose X_WC = frames::Pose::Identity();  ///< the camera at t_s (the ECM's joints then)
  SpotStatus spot_status{};
};

/// The links' frames L_i in W as Bullet has them now.
std::array<frames::Pose, kinematics::kMaxJoints> BulletLinkFrames(const World& world);

/// The image of tick `tick` from the world's state: the link frames of the last tick's record when
/// `from_tick_record` (lockstep after tick 0: the state the tick's samples describe), else Bullet's now; the
/// camera at X_WC (the ECM's pose at the same sim time).
ImageJob MakeImageJob(const World& world, const frames::Pose& X_WC, std::uint64_t tick, std::int64_t stamp,
                      bool from_tick_record, const SpotStatus& spot_status);

class FramePipeline {
 public:
  /// `view` and `writer` must outlive the pipeline. Throws for a bad renderer parameter.
  FramePipeline(const config::System& system, const model::Scene& scene, const SceneView& view,
                hfv::dds::Writer<hfv::msg::CameraImagePubSubType>& writer);
  ~FramePipeline();
  FramePipeline(const FramePipeline&) = delete;
  FramePipeline& operator=(const FramePipeline&) = delete;

  /// Draws one frame of `job` into the fallback image and sends nothing: the renderer's one-time work (some
  /// 30 ms on the first frame) is paid before tick 0. What the renderer draws does not depend on what it drew
  /// before. Call before StartThread.
  void WarmUp(const ImageJob& job);

  /// Sends the frame of `job`: renders it on the caller's thread, or, with the render thread running, hands it
  /// over (a job the thread has not started yet is replaced, counted in FramesReplaced). Records its stamp.
  void Publish(const ImageJob& job);

  /// Starts / stops (and joins) the render thread; StopThread on a stopped pipeline does nothing.
  void StartThread();
  void StopThread();

  /// The stamp [ns] of the image of `tick` if it is among the last 64 published, else -1. Physics thread only.
  std::int64_t StampOf(std::uint64_t tick) const;
  /// Frames sent (or attempted) so far; any thread.
  std::uint64_t Images() const { return images_.load(); }
  /// Jobs replaced before the render thread took them; read after StopThread.
  std::uint64_t FramesReplaced() const { return frames_replaced_; }

 private:
  struct OcclusionWindow {
    double start_s = 0.0, end_s = 0.0;  // sim time, [start, end)
    std::uint32_t mask = 0;             // bit i: end-effector landmark i hidden
  };
  struct Stamp {
    std::uint64_t tick = 0;
    std::int64_t stamp_ns = -1;
  };

  void RenderLoop();
  // Composes, renders and sends one frame (on the caller's thread, or on the render thread only).
  void RenderAndPublish(const ImageJob& job);

  const SceneView& view_;
  hfv::dds::Writer<hfv::msg::CameraImagePubSubType>& writer_;
  // Two threads: the frame is on the lockstep loop's critical path (docs/PERFORMANCE.md).
  render::ParallelRenderer renderer_;
  int width_ = 0, height_ = 0;  // px
  int spot_count_ = 0;
  std::vector<OcclusionWindow> occlusions_;  // sim.inject_occlusion
  std::uint32_t occluded_mask_ = 0;          // the landmarks hidden in the last image
  render::Scene render_scene_;
  std::unique_ptr<hfv::msg::CameraImage> fallback_image_;
  std::array<Stamp, 64> stamps_{};  // the stamps of the last images, by tick
  std::atomic<std::uint64_t> images_{0};
  // The render thread: one pending job at most (the newest), handed over under mutex_.
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable cv_;
  ImageJob job_;
  bool job_pending_ = false, stop_ = false;
  std::uint64_t frames_replaced_ = 0;
};

}  // namespace hfv::sim
