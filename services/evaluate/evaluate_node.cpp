#include "evaluate_node.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <optional>
#include <thread>
#include <utility>
#include <vector>
#include <sys/stat.h>

#include "dds/topics.hpp"
#include "enums/wire_enums.hpp"
#include "service/ready.hpp"

// How no ground-truth sample goes missing in
// lockstep: the sim's start gate awaits this judge's heartbeat ("evaluate": deploy/up --await-extra, as
// deploy/demo starts it), so tick 0 is heard; every reader here is RELIABLE and its listener moves each sample
// at once into a FIFO sized for the whole run (--max-sim-time), so the reader side never drops. What is left is
// the writer's history (the status class keeps 64 samples): a judge starved of CPU for more than 64 ticks (about
// 0.2 s of wall time at x10) would see the oldest samples replaced before it acknowledged them. That is not
// hidden: the judge counts them (a sequence gap, on_sample_lost) and the run fails with ticks_judged <
// ticks_total. Closing that last gap needs the sim to wait for the judge (an acknowledgement of each tick's
// ground truth, or a writer history that keeps every unacknowledged sample); hfv-sim does not do that yet.

namespace hfv::evaluate_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using SteadyClock = std::chrono::steady_clock;
using namespace std::chrono_literals;

// Reader FIFOs hold every sample of a run of `max_sim_time_s` (plus slack): the listener never drops one.
size_t RunCapacity(double max_sim_time_s, double tick_s) {
  return static_cast<size_t>(std::max(0.0, max_sim_time_s) / tick_s) + 4096;
}

}  // namespace

Evaluator::Evaluator(const hfv::service::Startup& startup, std::string out_dir, double max_sim_time_s, std::string scenario)
    : startup_(startup),
      scene_(startup.config),
      out_dir_(std::move(out_dir)),
      max_sim_time_s_(max_sim_time_s),
      scenario_(std::move(scenario)),
      lockstep_(startup.clock_mode == "lockstep"),
      participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-evaluate")),
      heartbeat_(participant_, "evaluate"),
      truth_reader_(participant_, topics::kGroundTruth,
                    RunCapacity(max_sim_time_s, scene_.tick_s)),
      clock_reader_(participant_, topics::kClock,
                    RunCapacity(max_sim_time_s, scene_.tick_s)),
      task_reader_(participant_, topics::kTaskState, 1 << 16),
      control_reader_(participant_, topics::kControlStatus,
                      RunCapacity(max_sim_time_s, scene_.tick_s)),
      ik_reader_(participant_, topics::kIkStatus,
                 RunCapacity(max_sim_time_s, scene_.tick_s)) {}

int Evaluator::Run() {
  const std::vector<hfv::service::ReadyCheck> checks = hfv::service::ReadyChecks(startup_.ports, participant_);
  if (!hfv::service::AwaitEndpoints("hfv-evaluate", heartbeat_, checks, 180s)) {
    return hfv::service::StopRequested() ? 3 : 1;
  }
  const auto wall_start = SteadyClock::now();
  bool wall_started = false;
  auto started_at = wall_start;
  uint64_t end_tick = kNoTick;
  std::string end_reason = "stopped";
  // Once the end is known, the judge waits for the ground truth up to it: it stops when every sample up to the
  // end has arrived, or 2 s after a sample at or past the end came while some before it are still missing (a
  // reliable repair takes about 50 ms; those are lost), or after 10 s without any new sample (the sim stopped).
  auto last_sample_at = SteadyClock::now();
  std::optional<SteadyClock::time_point> past_end_at;
  size_t truth_seen = 0;
  while (!hfv::service::StopRequested()) {
    Drain();
    const auto now = SteadyClock::now();
    if (truth_.size() != truth_seen) {
      truth_seen = truth_.size();
      last_sample_at = now;
    }
    if (!wall_started && !truth_.empty()) {
      wall_started = true;
      started_at = now;
    }
    if (end_tick == kNoTick && ended_) {
      end_tick = end_task_tick_;
      end_reason = hfv::enums::TaskPhaseName(end_phase_);
    }
    if (end_tick == kNoTick && last_clock_tick_ != kNoTick && SimTime(last_clock_tick_) > max_sim_time_s_) {
      end_tick = last_clock_tick_;
      end_reason = "sim-time limit";
    }
    if (end_tick != kNoTick) {
      if (contiguous_ != kNoTick && contiguous_ >= end_tick) break;
      if (!past_end_at && !truth_.empty() && truth_.rbegin()->first >= end_tick) past_end_at = now;
      if (past_end_at && now - *past_end_at > 2s) break;  // the missing ones show as ticks not judged
      if (now - last_sample_at > 10s) break;
    }
    heartbeat_.Publish(contiguous_ == kNoTick ? 0 : contiguous_, 0, msg::SERVICE_ACTIVE, msg::HOLD_NONE,
                       truth_.size(), truth_reader_.BadSamples(), 0, 0);
    std::this_thread::sleep_for(10ms);
  }
  Drain();
  if (end_tick == kNoTick) {  // stopped: judge what the sim's clock reached
    end_tick = last_clock_tick_ != kNoTick ? last_clock_tick_ : (truth_.empty() ? 0 : truth_.rbegin()->first);
  }
  const double wall_s = std::chrono::duration<double>(SteadyClock::now() - started_at).count();
  hfv::report::RunSummary summary = Summarise(end_tick);
  summary.set_wall_time_s(wall_s);
  summary.set_real_time_factor(wall_s > 0.0 ? summary.sim_time_s() / wall_s : 0.0);
  summary.set_end_phase(end_reason);
  std::printf("\n%s", hfv::metrics::FormatTable(summary).c_str());
  std::printf("run ended: %s\n", end_reason.c_str());
  if (truth_seq_gaps_ > 0 || truth_reader_.counters().lost_samples > 0 || truth_reader_.counters().dropped_samples > 0) {
    std::printf("ground truth: %llu samples missing by sequence number (%llu reported lost, %llu dropped here)\n",
                static_cast<unsigned long long>(truth_seq_gaps_),
                static_cast<unsigned long long>(truth_reader_.counters().lost_samples.load()),
                static_cast<unsigned long long>(truth_reader_.counters().dropped_samples.load()));
  }
  mkdir(out_dir_.c_str(), 0755);
  const std::string path = out_dir_ + "/summary.json";
  std::ofstream(path) << hfv::metrics::ToJson(summary);
  std::printf("summary: %s\n", path.c_str());
  std::fflush(stdout);
  return summary.all_met_bar() ? 0 : 3;
}

void Evaluator::Drain() {
  msg::Clock k0;
  while (clock_reader_.Pop(k0)) {
    const uint64_t tick = k0.header().tick();
    if (first_clock_tick_ == kNoTick) first_clock_tick_ = tick;
    if (last_clock_tick_ == kNoTick || tick > last_clock_tick_) last_clock_tick_ = tick;
  }
  msg::GroundTruth t;
  while (truth_reader_.Pop(t)) {
    if (truth_seq_ != kNoTick && t.header().seq() > truth_seq_ + 1) truth_seq_gaps_ += t.header().seq() - truth_seq_ - 1;
    truth_seq_ = t.header().seq();
    truth_[t.header().tick()] = t;
  }
  // The last tick up to which every ground-truth sample of the run has arrived.
  const uint64_t first = lockstep_ ? 0 : first_clock_tick_;
  if (first != kNoTick) {
    uint64_t next = contiguous_ == kNoTick ? first : contiguous_ + 1;
    while (truth_.count(next) != 0) contiguous_ = next++;
  }
  msg::ControlStatus c;
  while (control_reader_.Pop(c)) control_[c.header().tick()] = c;
  msg::IkStatus k;
  while (ik_reader_.Pop(k)) ik_[k.header().tick()] = k;
  msg::TaskState s;
  hfv::dds::ReceiveInfo info;
  while (task_reader_.Pop(s, &info)) {
    // Each state change is one sample; a gap in a writer's sequence numbers is a change this judge never saw.
    auto seq = task_seq_.find(info.writer);
    if (seq != task_seq_.end() && s.header().seq() > seq->second + 1) task_seq_gaps_ += s.header().seq() - seq->second - 1;
    task_seq_[info.writer] = s.header().seq();
    ReportProgress(s);
    tasks_[s.header().tick()] = s;
    if (s.phase() == msg::PHASE_DONE || s.phase() == msg::PHASE_FAULT) {
      if (!ended_) end_task_tick_ = s.header().tick();
      ended_ = true;
      end_phase_ = s.phase();
    }
  }
}

void Evaluator::ReportProgress(const msg::TaskState& s) {
  const double t = SimTime(s.header().tick());
  for (uint32_t i = 0; i < std::min<uint32_t>(s.spot_count(), msg::kMaxSpots); ++i) {
    if (s.spots()[i] != last_status_[i]) {
      std::printf("[%8.2f s] spot %u: %s (attempt %u)\n", t, i, hfv::enums::SpotStatusName(s.spots()[i]),
                  s.attempts()[i]);
      last_status_[i] = s.spots()[i];
    }
  }
  if (s.phase() != last_phase_) {
    if (s.phase() == msg::PHASE_DONE || s.phase() == msg::PHASE_FAULT || s.phase() == msg::PHASE_HOLD) {
      std::printf("[%8.2f s] task: %s\n", t, hfv::enums::TaskPhaseName(s.phase()));
    }
    last_phase_ = s.phase();
  }
  std::fflush(stdout);
}

hfv::report::RunSummary Evaluator::Summarise(uint64_t end_tick) {
  hfv::metrics::RunInfo info;
  info.f_d_n = startup_.config.task().f_d_n();
  info.f_max_n = startup_.config.task().f_max_n();
  const uint32_t visit = startup_.config.task().spots_to_visit();
  for (size_t i = 0; i < scene_.truth.X_WS.size() && (visit == 0 || i < visit); ++i) {
    info.X_WS.push_back(scene_.truth.X_WS[i]);
  }
  hfv::metrics::ImageModel image;
  image.intrinsics = scene_.intrinsics;
  image.X_WC = scene_.X_WC;
  image.ee_corners_T = scene_.landmarks.CornersInTool(scene_.landmarks.marker_height_m);
  image.sphere_radius_m = scene_.landmarks.sphere_radius_m;
  info.image = image;
  info.X_WR = scene_.X_WR;  // the controller's normals are in R
  // Lockstep: the start gate makes tick 0 the run's first; realtime: the first tick this judge heard.
  info.first_tick = lockstep_ || first_clock_tick_ == kNoTick ? 0 : first_clock_tick_;
  info.ticks_total = end_tick >= info.first_tick ? end_tick - info.first_tick + 1 : 0;
  std::vector<hfv::metrics::TickSample> samples;
  const msg::TaskState* task = nullptr;
  auto task_it = tasks_.begin();
  for (const auto& [tick, gt] : truth_) {
    if (tick < info.first_tick) continue;
    if (tick > end_tick) break;
    while (task_it != tasks_.end() && task_it->first <= tick) task = &(task_it++)->second;
    hfv::metrics::TickSample s;
    s.tick = tick;
    s.sim_time_s = SimTime(tick);
    s.step_s = startup_.config.sim().physics_step_s();
    if (task != nullptr) {
      s.phase = task->phase();
      s.current_spot = task->current_spot();
      for (size_t i = 0; i < s.spot_status.size(); ++i) s.spot_status[i] = task->spots()[i];
    }
    s.normal_force_n.assign(gt.normal_force_samples_n().begin(),
                            gt.normal_force_samples_n().begin() + std::min<uint32_t>(gt.sample_count(), 64));
    s.peak_tangential_force_n = gt.peak_tangential_force_n();
    const hfv::frames::Pose X_WT =
        hfv::frames::FromPositionQuaternion(gt.X_WT_position_m().data(), gt.X_WT_orientation_xyzw().data());
    s.tip_W = X_WT.translation();
    s.tool_z_W = X_WT.linear().col(2);
    s.tool_x_W = X_WT.linear().col(0);
    s.contact_normal_W = hfv::frames::Vec3(gt.contact_normal_W()[0], gt.contact_normal_W()[1], gt.contact_normal_W()[2]);
    s.penetration_m = gt.penetration_m();
    for (size_t i = 0; i < 4; ++i) {
      s.ee_image_px[i] = hfv::camera::Vec2(gt.ee_landmarks_image_px()[2 * i], gt.ee_landmarks_image_px()[2 * i + 1]);
    }
    if (scene_.ecm_moves) {
      s.camera_moves = true;
      s.X_WC = hfv::frames::FromPositionQuaternion(gt.X_WC_position_m().data(), gt.X_WC_orientation_xyzw().data());
    }
    auto c = control_.find(tick);
    if (c != control_.end()) {
      s.servo_error_px_reported = c->second.servo_error_px_rms();
      s.controller_holding = c->second.holding();
      s.control_reported = true;
      s.control_target_spot = c->second.target_spot();
      const auto& nc = c->second.normal_camera_R();
      const auto& nt = c->second.normal_target_R();
      s.normal_camera_R_reported = hfv::frames::Vec3(nc[0], nc[1], nc[2]);
      s.normal_target_R_reported = hfv::frames::Vec3(nt[0], nt[1], nt[2]);
      s.normal_samples_reported = c->second.normal_samples();
    }
    auto k = ik_.find(tick);
    if (k != ik_.end()) {
      s.ik_failure = k->second.holding() && (k->second.hold_reason() == msg::HOLD_UNREACHABLE ||
                                             k->second.hold_reason() == msg::HOLD_NOT_CONVERGED);
    }
    samples.push_back(std::move(s));
  }
  hfv::report::RunSummary r = hfv::metrics::ComputeSummary(info, samples);
  if (task_seq_gaps_ > 0) {
    r.add_run_failed_bounds("task_state: " + std::to_string(task_seq_gaps_) + " state changes missed");
    r.set_all_met_bar(false);
  }
  r.set_scenario(scenario_);
  r.set_profile(startup_.config.name());
  r.set_feature_source(hfv::config::FeatureSource_Name(startup_.config.features().source()));
  r.set_depth_source(hfv::config::DepthSource_Name(startup_.config.features().depth_source()));
  r.set_clock_mode(startup_.clock_mode);
  r.set_force_mode(hfv::config::ForceMode_Name(startup_.config.controller().force_mode()));
  return r;
}

}  // namespace hfv::evaluate_service
