// hfv-evaluate: watches a run and judges it against MISSION §9 from ground truth. It records, per tick, the
// sim's true 1 kHz normal force and tip pose (hfv/ground_truth), the supervisor's phase and spot statuses
// (hfv/task_state), the controller's servo error and holds (hfv/control_status) and the IK's failures
// (PSM1/ik_status); prints each spot's progress as it happens; and when the task ends (DONE or FAULT), the
// sim-time limit passes, or it is stopped, computes the figures (common/metrics), prints the per-spot table,
// and writes summary.json (hfv.report.RunSummary as JSON, proto field names) into --out.
// Exit: 0 if every spot was sutured and met the bar, 3 if not, 1 on a start-up error.
#include <hfv/msg/hfvPubSubTypes.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <sys/stat.h>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "metrics/run_metrics.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"
#include "service/ready.hpp"
#include "service/service.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using SteadyClock = std::chrono::steady_clock;
using namespace std::chrono_literals;

const hfv::service::ServiceInfo kInfo{
    "hfv-evaluate", "judges a suturing run against MISSION §9 from ground truth and writes summary.json",
    "Reads:  hfv/ground_truth, hfv/task_state, hfv/control_status, PSM1/ik_status, hfv/clock\n"
    "Writes: hfv/heartbeat; files: <out>/summary.json, the per-spot table on stdout\n"
    "Extra flags:\n"
    "  --out DIR             where summary.json goes (created; default .)\n"
    "  --max-sim-time S      give up after S seconds of sim time (default 600)\n"
    "  --scenario NAME       recorded in the summary (default: default)\n"
    "Exit: 0 all spots sutured and meeting the bar, 3 otherwise, 1 start-up error.\n"};

const char* PhaseName(uint32_t p) {
  static const char* names[] = {"INIT", "HOME", "SELECT", "SERVO", "CONTACT_DWELL",
                                "STITCH", "RETRACT", "DONE", "HOLD", "FAULT"};
  return p < 10 ? names[p] : "?";
}

class Evaluator {
 public:
  Evaluator(const hfv::service::Startup& startup, std::string out_dir, double max_sim_time_s, std::string scenario)
      : startup_(startup),
        scene_(startup.config),
        out_dir_(std::move(out_dir)),
        max_sim_time_s_(max_sim_time_s),
        scenario_(std::move(scenario)),
        participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-evaluate")),
        heartbeat_(participant_, "evaluate"),
        truth_reader_(participant_, topics::kGroundTruth, participant_.Profile(QosClass::kStatus), 1 << 15),
        task_reader_(participant_, topics::kTaskState, participant_.Profile(QosClass::kState), 4096),
        control_reader_(participant_, topics::kControlStatus, participant_.Profile(QosClass::kStatus), 1 << 15),
        ik_reader_(participant_, topics::kIkStatus, participant_.Profile(QosClass::kStatus), 1 << 15) {}

  int Run() {
    const std::vector<hfv::service::ReadyCheck> checks = {
        {"a hfv/ground_truth writer", [&] { return truth_reader_.counters().matched >= 1; }},
        {"a hfv/task_state writer", [&] { return task_reader_.counters().matched >= 1; }},
        {"a hfv/control_status writer", [&] { return control_reader_.counters().matched >= 1; }},
        {"a PSM1/ik_status writer", [&] { return ik_reader_.counters().matched >= 1; }},
    };
    if (!hfv::service::AwaitEndpoints("hfv-evaluate", heartbeat_, checks, 180s)) {
      return hfv::service::StopRequested() ? 3 : 1;
    }
    const auto wall_start = SteadyClock::now();
    bool wall_started = false;
    auto started_at = wall_start;
    uint64_t end_tick = UINT64_MAX;
    std::string end_reason = "stopped";
    while (!hfv::service::StopRequested()) {
      Drain();
      if (!wall_started && !truth_.empty()) {
        wall_started = true;
        started_at = SteadyClock::now();
      }
      if (end_tick == UINT64_MAX && ended_) {
        end_tick = end_task_tick_;
        end_reason = PhaseName(end_phase_);
      }
      if (end_tick == UINT64_MAX && !truth_.empty() && LastSimTime() > max_sim_time_s_) {
        end_tick = truth_.rbegin()->first;
        end_reason = "sim-time limit";
      }
      if (end_tick != UINT64_MAX && !truth_.empty() && truth_.rbegin()->first >= end_tick) break;
      heartbeat_.Publish(truth_.empty() ? 0 : truth_.rbegin()->first, 0, msg::SERVICE_ACTIVE, msg::HOLD_NONE,
                         truth_.size(), truth_reader_.BadSamples(), 0, 0);
      std::this_thread::sleep_for(20ms);
    }
    Drain();
    const double wall_s = std::chrono::duration<double>(SteadyClock::now() - started_at).count();
    hfv::report::RunSummary summary = Summarise(end_tick);
    summary.set_wall_time_s(wall_s);
    summary.set_real_time_factor(wall_s > 0.0 ? summary.sim_time_s() / wall_s : 0.0);
    summary.set_end_phase(end_reason);
    std::printf("\n%s", hfv::metrics::FormatTable(summary).c_str());
    std::printf("run ended: %s\n", end_reason.c_str());
    mkdir(out_dir_.c_str(), 0755);
    const std::string path = out_dir_ + "/summary.json";
    std::ofstream(path) << hfv::metrics::ToJson(summary);
    std::printf("summary: %s\n", path.c_str());
    std::fflush(stdout);
    return summary.all_met_bar() ? 0 : 3;
  }

 private:
  // Sim time of a tick: the sim advances exactly steps_per_tick physics steps per tick in both clock modes
  // (header stamps are sim time only in lockstep; in realtime they are CLOCK_MONOTONIC).
  double SimTime(uint64_t tick) const { return static_cast<double>(tick) * scene_.tick_s; }
  double LastSimTime() const { return truth_.empty() ? 0.0 : SimTime(truth_.rbegin()->first); }

  void Drain() {
    msg::GroundTruth t;
    while (truth_reader_.Pop(t)) truth_[t.header().tick()] = t;
    msg::ControlStatus c;
    while (control_reader_.Pop(c)) control_[c.header().tick()] = c;
    msg::IkStatus k;
    while (ik_reader_.Pop(k)) ik_[k.header().tick()] = k;
    msg::TaskState s;
    while (task_reader_.Pop(s)) {
      ReportProgress(s);
      tasks_[s.header().tick()] = s;
      if (s.phase() == msg::PHASE_DONE || s.phase() == msg::PHASE_FAULT) {
        if (!ended_) end_task_tick_ = s.header().tick();
        ended_ = true;
        end_phase_ = s.phase();
      }
    }
  }

  void ReportProgress(const msg::TaskState& s) {
    const double t = SimTime(s.header().tick());
    for (uint32_t i = 0; i < std::min<uint32_t>(s.spot_count(), msg::kMaxSpots); ++i) {
      if (s.spots()[i] != last_status_[i]) {
        static const char* names[] = {"pending", "target", "done", "failed"};
        std::printf("[%8.2f s] spot %u: %s (attempt %u)\n", t, i, s.spots()[i] < 4 ? names[s.spots()[i]] : "?",
                    s.attempts()[i]);
        last_status_[i] = s.spots()[i];
      }
    }
    if (s.phase() != last_phase_) {
      if (s.phase() == msg::PHASE_DONE || s.phase() == msg::PHASE_FAULT || s.phase() == msg::PHASE_HOLD) {
        std::printf("[%8.2f s] task: %s\n", t, PhaseName(s.phase()));
      }
      last_phase_ = s.phase();
    }
    std::fflush(stdout);
  }

  hfv::report::RunSummary Summarise(uint64_t end_tick) {
    hfv::metrics::RunInfo info;
    info.f_d_n = startup_.config.task().f_d_n();
    info.f_max_n = startup_.config.task().f_max_n();
    info.dwell_window_s = startup_.config.task().dwell_s();
    const uint32_t visit = startup_.config.task().spots_to_visit();
    for (size_t i = 0; i < scene_.X_WS.size() && (visit == 0 || i < visit); ++i) {
      info.spot_centres_W.push_back(scene_.X_WS[i].translation());
    }
    std::vector<hfv::metrics::TickSample> samples;
    const msg::TaskState* task = nullptr;
    auto task_it = tasks_.begin();
    for (const auto& [tick, gt] : truth_) {
      if (tick > end_tick) break;
      while (task_it != tasks_.end() && task_it->first <= tick) task = &(task_it++)->second;
      hfv::metrics::TickSample s;
      s.tick = tick;
      s.sim_time_s = SimTime(tick);
      s.step_s = startup_.config.sim().physics_step_s();
      if (task != nullptr) {
        s.phase = task->phase();
        s.current_spot = task->current_spot();
        for (int i = 0; i < 8; ++i) s.spot_status[i] = task->spots()[i];
      }
      s.normal_force_n.assign(gt.normal_force_samples_n().begin(),
                              gt.normal_force_samples_n().begin() + std::min<uint32_t>(gt.sample_count(), 64));
      const hfv::frames::Pose X_WT =
          hfv::frames::FromPositionQuaternion(gt.X_WT_position_m().data(), gt.X_WT_orientation_xyzw().data());
      s.tip_W = X_WT.translation();
      s.tool_z_W = X_WT.linear().col(2);
      auto c = control_.find(tick);
      if (c != control_.end()) {
        s.servo_error_px = c->second.servo_error_px_rms();
        s.controller_holding = c->second.holding();
      }
      auto k = ik_.find(tick);
      if (k != ik_.end()) {
        s.ik_failure = k->second.holding() && (k->second.hold_reason() == msg::HOLD_UNREACHABLE ||
                                               k->second.hold_reason() == msg::HOLD_NOT_CONVERGED);
      }
      samples.push_back(std::move(s));
    }
    hfv::report::RunSummary r = hfv::metrics::ComputeSummary(info, samples);
    r.set_scenario(scenario_);
    r.set_profile(startup_.config.name());
    r.set_feature_source(hfv::config::FeatureSource_Name(startup_.config.features().source()));
    r.set_depth_source(hfv::config::DepthSource_Name(startup_.config.features().depth_source()));
    r.set_clock_mode(startup_.clock_mode);
    r.set_force_mode(hfv::config::ForceMode_Name(startup_.config.controller().force_mode()));
    return r;
  }

  const hfv::service::Startup& startup_;
  hfv::model::Scene scene_;
  std::string out_dir_;
  double max_sim_time_s_;
  std::string scenario_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth_reader_;
  hfv::dds::Reader<msg::TaskStatePubSubType> task_reader_;
  hfv::dds::Reader<msg::ControlStatusPubSubType> control_reader_;
  hfv::dds::Reader<msg::IkStatusPubSubType> ik_reader_;
  std::map<uint64_t, msg::GroundTruth> truth_;
  std::map<uint64_t, msg::ControlStatus> control_;
  std::map<uint64_t, msg::IkStatus> ik_;
  std::map<uint64_t, msg::TaskState> tasks_;
  std::array<uint32_t, 8> last_status_{};
  uint32_t last_phase_ = 0;
  bool ended_ = false;
  uint64_t end_task_tick_ = 0;
  uint32_t end_phase_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {"--out", "--max-sim-time", "--scenario"},
                            [](const hfv::service::Startup& startup) {
                              std::string out = ".", scenario = "default";
                              double max_sim = 600.0;
                              for (size_t i = 0; i + 1 < startup.options.extra.size(); i += 2) {
                                const std::string& k = startup.options.extra[i];
                                const std::string& v = startup.options.extra[i + 1];
                                if (k == "--out") out = v;
                                if (k == "--scenario") scenario = v;
                                if (k == "--max-sim-time") max_sim = std::stod(v);
                              }
                              Evaluator e(startup, out, max_sim, scenario);
                              return e.Run();
                            });
}
