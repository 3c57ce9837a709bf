// hfv-camera: features from the endoscope image (common/vision): the end-effector landmark blobs with sub-pixel
// centroids, their order, depths (PnP on the known quartet by default; truth or desired by config), and the
// target spot's frame estimate with its uncertainty and its desired features s_d, from its skin quartet (PnP on
// the averaged centres, lifted by the told marker height, latched while the tool covers it). It is told no spot
// pose, no normal and no surface: the target is the quartet the supervisor has coloured as such. Every image of
// tick n gives hfv/features(n) and hfv/spot_targets(n).
//
// Images are taken into one buffer of the reader's (dds::TakeReader: one deserialisation copy, which checks the
// payload's length, so a truncated or malformed image is counted and dropped; a zero-copy loan of a plain type is
// not deserialised at all, docs/FAULTS.md) and processed on the reader's listener thread, in order, one at a
// time. Depth `truth` and the oracle mode also need the tick's hfv/ground_truth, and a moving endoscope
// (ecm_view.enabled) the tick's ECM/measured_cp (the camera pose the image was taken from, X_EC, composed with the
// told calibration: model::Scene::ToldCameraInR): there the listener only copies the image into a slot, and a
// thread of the camera's own waits for that tick's samples (up to the lockstep wall timeout; realtime: 2 ticks)
// and processes it. The image listener never waits for another topic (why: camera_node.cpp). An image whose
// camera pose did not come gives features with valid = false: in an unknown frame they would mislead.
// Safe output: a frame whose four landmarks are not all found, not confidently ordered or fit badly gives
// features with valid = false (never a partial or mis-ordered set marked valid).
// Reads ECM/image_raw (image QoS class, RGB8), for those two modes only hfv/ground_truth (status), and with a
// moving endoscope ECM/measured_cp (sensor). Writes
// hfv/features (sensor: s in px from the principal point, depths in m, in C), hfv/spot_targets (state: s_d in px,
// the spot frame estimate in C, m and rad) and hfv/heartbeat (service "camera"). lockstep: heartbeat ACTIVE once
// its endpoints have matched (120 s wall, else exit 1), and one after each frame; realtime: no handshake.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "model/extractor_params.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"
#include "vision/extractor.hpp"

namespace hfv::camera_service {

namespace msg = hfv::msg;

class CameraNode {
 public:
  explicit CameraNode(const hfv::service::Startup& startup);
  ~CameraNode() { StopWaitThread(); }
  CameraNode(const CameraNode&) = delete;
  CameraNode& operator=(const CameraNode&) = delete;
  int Run();

 private:
  void PublishHeartbeat();
  void OnImage(const msg::CameraImage& m);
  void WaitLoop();
  bool TruthOf(uint64_t tick, hfv::vision::TruthInput* truth);
  bool CameraPoseOf(uint64_t tick);
  void StopWaitThread();
  void Process(const msg::CameraImage& m, const hfv::vision::TruthInput* truth_ptr, bool pose_ok = true);

  const hfv::service::Startup& startup_;
  hfv::model::Scene scene_;
  hfv::vision::ExtractorParams params_;
  hfv::vision::FeatureExtractor extractor_;
  bool needs_truth_;
  bool needs_pose_;  // ecm_view.enabled: each image's camera pose from ECM/measured_cp of its tick
  bool needs_wait_;  // needs_truth_ or needs_pose_: the image goes through the slot to WaitLoop
  std::chrono::milliseconds wall_timeout_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Writer<msg::FeaturesPubSubType> features_writer_;
  hfv::dds::Writer<msg::SpotTargetsPubSubType> spots_writer_;
  std::unique_ptr<hfv::dds::Reader<msg::GroundTruthPubSubType>> truth_reader_;  // truth depth / oracle only
  std::unique_ptr<hfv::dds::Reader<msg::CartesianPosePubSubType>> ecm_cp_reader_;  // a moving endoscope only
  std::atomic<bool> ready_{false};
  bool was_valid_ = false;        // Process()'s thread only (the listener, or WaitLoop)
  int last_tracked_frames_ = 0;
  std::atomic<uint64_t> frames_{0}, valid_{0}, tracked_{0}, bad_images_{0}, last_tick_{0};
  // Truth depth / oracle / moving endoscope only: the image slot between the listener and WaitLoop.
  std::mutex slot_mutex_;
  std::condition_variable slot_cv_;
  std::unique_ptr<msg::CameraImage> slot_ = std::make_unique<msg::CameraImage>();
  bool slot_full_ = false;
  std::atomic<bool> truth_stop_{false};
  std::atomic<uint64_t> without_truth_{0}, without_pose_{0}, replaced_{0};
  std::thread wait_thread_;
  hfv::dds::TakeReader<msg::CameraImagePubSubType> image_reader_;  // last: its listener uses the members above
};

}  // namespace hfv::camera_service
