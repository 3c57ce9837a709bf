#include "camera_node.hpp"

#include <algorithm>
#include <cstdio>
#include <utility>
#include <vector>

#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/ready.hpp"
#include "service/log.hpp"

// Why the image listener never waits for another topic: Fast DDS 2.9 hands a sample
// that is not addressed to one reader (a topic with several readers) to every reader on the receiving port in
// turn, each under that reader's mutex, which a waiting image listener holds; so the UDP receive thread carrying
// the ground truth stopped at the image reader and never reached the truth reader (with the image over UDP, the
// listener was that thread itself), and every tick stalled until the wall timeout.

namespace hfv::camera_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using namespace std::chrono_literals;

uint32_t WireDepth(hfv::vision::DepthMode m) {
  switch (m) {
    case hfv::vision::DepthMode::kTruth: return msg::DEPTH_TRUTH;
    case hfv::vision::DepthMode::kDesired: return msg::DEPTH_DESIRED;
    case hfv::vision::DepthMode::kPnp: break;
  }
  return msg::DEPTH_PNP;
}

}  // namespace

CameraNode::CameraNode(const hfv::service::Startup& startup)
    : startup_(startup),
      scene_(startup.config),
      params_(hfv::model::MakeExtractorParams(startup.config, scene_)),
      extractor_(params_),
      needs_truth_(params_.oracle || params_.depth == hfv::vision::DepthMode::kTruth),
      needs_pose_(scene_.ecm_moves),
      needs_wait_(needs_truth_ || needs_pose_),
      wall_timeout_(static_cast<int64_t>(1000.0 * startup.config.sim().lockstep_wall_timeout_s())),
      participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-camera")),
      heartbeat_(participant_, "camera"),
      features_writer_(participant_, topics::kFeatures),
      spots_writer_(participant_, topics::kSpotTargets),
      // Ground truth only when it is used (truth depth, oracle): otherwise its per-tick sample is not even sent.
      truth_reader_(needs_truth_ ? std::make_unique<hfv::dds::Reader<msg::GroundTruthPubSubType>>(
                                       participant_, topics::kGroundTruth, 256)
                                 : nullptr),
      ecm_cp_reader_(needs_pose_ ? std::make_unique<hfv::dds::Reader<msg::CartesianPosePubSubType>>(
                                       participant_, topics::kEcmMeasuredCp, 256)
                                 : nullptr),
      image_reader_(participant_, topics::kImage,
                    [this](const msg::CameraImage& m, const hfv::dds::ReceiveInfo&) { OnImage(m); }) {
  if (needs_wait_) wait_thread_ = std::thread([this] { WaitLoop(); });
}

int CameraNode::Run() {
  std::vector<hfv::service::ReadyCheck> checks = hfv::service::ReadyChecks(startup_.ports, participant_);
  if (needs_truth_) checks.push_back({"a hfv/ground_truth writer", [&] { return truth_reader_->counters().matched >= 1; }});
  if (needs_pose_) checks.push_back({"an ECM/measured_cp writer", [&] { return ecm_cp_reader_->counters().matched >= 1; }});
  if (startup_.clock_mode == "lockstep" && !hfv::service::AwaitEndpoints("hfv-camera", heartbeat_, checks, 120s)) {
    return hfv::service::StopRequested() ? 0 : 1;
  }
  ready_ = true;
  while (!hfv::service::SleepUnlessStopped(100ms)) PublishHeartbeat();
  StopWaitThread();
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-camera: stopped after %llu frames (%llu valid, %llu of them tracked through a lost sphere)\n",
               static_cast<unsigned long long>(frames_.load()), static_cast<unsigned long long>(valid_.load()),
               static_cast<unsigned long long>(tracked_.load()));
  if (needs_truth_) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-camera: %llu frames without their tick's ground truth, %llu replaced before processing\n",
                 static_cast<unsigned long long>(without_truth_.load()),
                 static_cast<unsigned long long>(replaced_.load()));
  }
  if (needs_pose_) {
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-camera: %llu frames without their tick's camera pose (features invalid)\n",
                       static_cast<unsigned long long>(without_pose_.load()));
  }
  return 0;
}

void CameraNode::PublishHeartbeat() {
  heartbeat_.Publish(last_tick_.load(), 0, ready_ ? msg::SERVICE_ACTIVE : msg::SERVICE_STARTING, msg::HOLD_NONE,
                     frames_.load(), image_reader_.BadSamples() + (truth_reader_ ? truth_reader_->BadSamples() : 0) +
                         (ecm_cp_reader_ ? ecm_cp_reader_->BadSamples() : 0) + bad_images_.load(),
                     image_reader_.counters().deadline_misses.load(), 0);
}

// Listener thread of the image reader.
void CameraNode::OnImage(const msg::CameraImage& m) {
  const int w = static_cast<int>(m.width()), h = static_cast<int>(m.height());
  if (m.encoding() != msg::ENCODING_RGB8 || w != params_.intrinsics.width_px || h != params_.intrinsics.height_px ||
      m.step() < static_cast<uint32_t>(3 * w) || static_cast<size_t>(m.step()) * h > m.data().size()) {
    bad_images_++;
    return;
  }
  if (!needs_wait_) {
    Process(m, nullptr);
    return;
  }
  // Truth depth / oracle / a moving endoscope: hand the image to WaitLoop (one slot; in lockstep the sim sends the next image only
  // after this one's features, so a frame is replaced only once its tick was given up, or in realtime).
  {
    std::lock_guard<std::mutex> lock(slot_mutex_);
    if (slot_full_) replaced_++;
    *slot_ = m;
    slot_full_ = true;
  }
  slot_cv_.notify_one();
}

// The camera's own thread, which may wait for other topics without holding a DDS thread.
void CameraNode::WaitLoop() {
  auto image = std::make_unique<msg::CameraImage>();
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(slot_mutex_);
      slot_cv_.wait(lock, [&] { return slot_full_ || truth_stop_; });
      if (truth_stop_) return;
      std::swap(image, slot_);
      slot_full_ = false;
    }
    const uint64_t tick = image->header().tick();
    const bool pose_ok = !needs_pose_ || CameraPoseOf(tick);
    hfv::vision::TruthInput truth;
    const bool truth_ok = needs_truth_ && TruthOf(tick, &truth);
    if (truth_stop_) return;
    Process(*image, truth_ok ? &truth : nullptr, pose_ok);
  }
}

// The tick's ground truth (truth depth, oracle); false, logged once, when it does not come in time.
bool CameraNode::TruthOf(uint64_t tick, hfv::vision::TruthInput* truth) {
  msg::GroundTruth gt;
  if (truth_reader_->PopUntil(gt, [&](const msg::GroundTruth& g) { return g.header().tick() >= tick; },
                              wall_timeout_) &&
      gt.header().tick() == tick) {
    for (int i = 0; i < 4; ++i) {
      truth->ee_C_m[i] = hfv::frames::Vec3(gt.ee_landmarks_C_m()[3 * i], gt.ee_landmarks_C_m()[3 * i + 1],
                                           gt.ee_landmarks_C_m()[3 * i + 2]);
      truth->ee_image_centred_px[i] =
          Eigen::Vector2d(gt.ee_landmarks_image_px()[2 * i], gt.ee_landmarks_image_px()[2 * i + 1]);
    }
    return true;
  }
  if (!truth_stop_ && without_truth_++ == 0) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-camera: tick %llu: no hfv/ground_truth of that tick within %lld ms\n",
                       static_cast<unsigned long long>(tick), static_cast<long long>(wall_timeout_.count()));
  }
  return false;
}

// A moving endoscope: the camera pose of the tick's image, from ECM/measured_cp of that tick (lockstep: up to the
// wall timeout; realtime: up to two ticks), handed to the extractor. False, logged once, when it does not come.
bool CameraNode::CameraPoseOf(uint64_t tick) {
  msg::CartesianPose cp;
  const auto timeout = startup_.clock_mode == "lockstep"
                           ? wall_timeout_
                           : std::chrono::milliseconds(static_cast<int64_t>(std::ceil(2000.0 * scene_.tick_s)));
  if (ecm_cp_reader_->PopUntil(cp, [&](const msg::CartesianPose& c) { return c.header().tick() >= tick; }, timeout) &&
      cp.header().tick() == tick && cp.valid()) {
    const hfv::frames::Pose X_EC = hfv::frames::FromPositionQuaternion(cp.position_m().data(), cp.orientation_xyzw().data());
    if (hfv::frames::IsValidPose(X_EC)) {
      extractor_.SetCameraPose(scene_.ToldCameraInR(X_EC));
      return true;
    }
  }
  if (!truth_stop_ && without_pose_++ == 0) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-camera: tick %llu: no valid ECM/measured_cp of that tick within %lld ms: its features are invalid\n",
                       static_cast<unsigned long long>(tick), static_cast<long long>(timeout.count()));
  }
  return false;
}

void CameraNode::StopWaitThread() {
  if (!wait_thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(slot_mutex_);
    truth_stop_ = true;
  }
  slot_cv_.notify_one();
  if (truth_reader_) truth_reader_->Interrupt();
  if (ecm_cp_reader_) ecm_cp_reader_->Interrupt();
  wait_thread_.join();
}

// One valid image (and its tick's truth, or nullptr) -> features(n) and spot targets(n).
void CameraNode::Process(const msg::CameraImage& m, const hfv::vision::TruthInput* truth_ptr, bool pose_ok) {
  const uint64_t tick = m.header().tick();
  if (startup_.clock_mode == "lockstep") hfv::service::SetLogSimTime(m.header().stamp_ns());  // sim time
  const int w = static_cast<int>(m.width()), h = static_cast<int>(m.height());
  const cv::Mat image(h, w, CV_8UC3, const_cast<uint8_t*>(m.data().data()), m.step());
  const hfv::vision::FrameResult& r = extractor_.Process(image, tick, truth_ptr);
  const int64_t stamp = m.header().stamp_ns();

  msg::Features f;
  hfv::dds::Stamp(f, tick, stamp, "C");
  for (int i = 0; i < 8; ++i) f.s_px()[i] = r.features.s_px[i];
  for (int i = 0; i < 4; ++i) f.depth_m()[i] = r.features.depth_m[i];
  f.depth_source(WireDepth(r.features.depth_mode));
  f.valid(r.features.valid && pose_ok);
  f.ordering_confident(r.features.ordering_confident);
  f.points_found(static_cast<uint32_t>(r.features.points_found));
  f.residual_px(r.features.residual_px);
  f.quality(r.features.quality);
  f.from_oracle(r.features.from_oracle);
  features_writer_.Write(f);
  // The spot targets and the bookkeeping below the loop's priority: the features are out (service::LeaveThePath).
  const int path_priority = hfv::service::LeaveThePath(startup_.options.rt_priority);

  msg::SpotTargets st;
  hfv::dds::Stamp(st, tick, stamp, "C");
  const size_t n = std::min<size_t>(r.spots.size(), msg::kMaxSpots);
  st.count(static_cast<uint32_t>(n));
  for (size_t i = 0; i < n; ++i) {
    const hfv::vision::SpotResult& s = r.spots[i];
    msg::SpotTarget& o = st.spots()[i];
    o.spot_id(static_cast<uint32_t>(s.spot_id));
    for (int k = 0; k < 8; ++k) o.s_d_px()[k] = s.s_d_px[k];
    for (int k = 0; k < 4; ++k) o.depth_m()[k] = s.depth_m[k];
    for (int k = 0; k < 3; ++k) {
      o.normal_C()[k] = s.normal_C[k];
      o.position_C_m()[k] = s.position_C_m[k];
      o.x_axis_C()[k] = s.X_CS.linear()(k, 0);
    }
    o.normal_sigma_rad(s.normal_sigma_rad);
    o.position_sigma_m(s.position_sigma_m);
    o.fit_residual_px(s.residual_px);
    o.frames_averaged(static_cast<uint32_t>(s.frames_averaged));
    o.valid(s.valid);
    o.visible(s.visible);
    o.latched(s.latched);
    o.latched_tick(s.latched_tick);
  }
  spots_writer_.Write(st);
  if (was_valid_ && !r.features.valid) {  // say once why the features were lost
    hfv::service::Logf(hfv::service::LogLevel::kWarn,
                 "hfv-camera: tick %llu: end-effector features lost: %d complete blobs, %d rejected, residual "
                 "%.3f px, ordering %s, tracked for %d frames before\n",
                 static_cast<unsigned long long>(tick), r.features.points_found, r.features.points_rejected,
                 r.features.residual_px, r.features.ordering_confident ? "confident" : "not confident",
                 last_tracked_frames_);
  }
  was_valid_ = r.features.valid;
  last_tracked_frames_ = r.features.tracked_frames;
  frames_++;
  if (r.features.valid) valid_++;
  if (r.features.valid && r.features.tracked) tracked_++;
  last_tick_ = tick;
  if (startup_.clock_mode == "lockstep") PublishHeartbeat();
  hfv::service::BackOnThePath(path_priority);
}

}  // namespace hfv::camera_service
