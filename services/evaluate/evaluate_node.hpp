// hfv-evaluate: the judge. Watches a run and grades it against the bar from ground truth on the true surface
// (definitions: common/metrics/run_metrics.hpp). Per tick it records hfv/ground_truth (true 1 kHz normal and
// friction force, tip pose, contact normal and penetration, the true camera's image of the end-effector
// landmarks), hfv/task_state (current spot, attempts, retracts), hfv/control_status (servo error as
// self-reported only, holds, the camera's and the force-refined spot normal, graded without a bound) and
// PSM1/ik_status (IK failures); prints each spot's progress; and when the task ends (DONE or FAULT), the sim-time
// limit passes, or it is stopped, computes the figures against the true scene (model::TrueScene), prints the
// per-spot table, and writes summary.json (hfv.report.RunSummary as JSON, proto field names) into --out.
//
// Every tick judged. ticks_total counts the sim's clock ticks of the run (hfv/clock: from tick 0 in lockstep, or
// the first tick heard in realtime, to the tick the task ended), ticks_judged the ground-truth samples of those
// ticks that were used; a run in which they differ fails the bar, whatever its spots did, and so does one in
// which a task-state change was missed (a gap in the supervisor's sequence numbers). The heartbeat's tick (service
// "evaluate") is the last tick up to which every ground-truth sample has arrived. In realtime the ground truth is
// best effort (KEEP_LAST 4) and the sim does not wait: a lost sample fails the run there too (lockstep delivery:
// evaluate_node.cpp).
// The control status has its own reader and FIFO and is never waited for: a tick whose status is missing only
// leaves that tick's controller-reported figures absent (the normal errors -1), and is still judged.
// Exit: 0 if every spot was sutured and met the bar and every tick was judged, 3 if not, 1 on a start-up error.
// Not a real-time loop: it polls its readers every 10 ms; each reader's listener moves every sample into a FIFO
// sized for the whole run (--max-sim-time), and the run's samples are kept in memory until the end.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <cstdint>
#include <map>
#include <string>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "metrics/run_metrics.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"

namespace hfv::evaluate_service {

namespace msg = hfv::msg;

constexpr uint64_t kNoTick = UINT64_MAX;

class Evaluator {
 public:
  Evaluator(const hfv::service::Startup& startup, std::string out_dir, double max_sim_time_s, std::string scenario);
  int Run();

 private:
  // Sim time of a tick: the sim advances exactly steps_per_tick physics steps per tick in both clock modes
  // (header stamps are sim time only in lockstep; in realtime they are CLOCK_MONOTONIC).
  double SimTime(uint64_t tick) const { return static_cast<double>(tick) * scene_.tick_s; }

  void Drain();
  void ReportProgress(const msg::TaskState& s);
  hfv::report::RunSummary Summarise(uint64_t end_tick);

  const hfv::service::Startup& startup_;
  hfv::model::Scene scene_;
  std::string out_dir_;
  double max_sim_time_s_;
  std::string scenario_;
  bool lockstep_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth_reader_;
  hfv::dds::Reader<msg::ClockPubSubType> clock_reader_;
  hfv::dds::Reader<msg::TaskStatePubSubType> task_reader_;
  hfv::dds::Reader<msg::ControlStatusPubSubType> control_reader_;
  hfv::dds::Reader<msg::IkStatusPubSubType> ik_reader_;
  std::map<uint64_t, msg::GroundTruth> truth_;
  std::map<uint64_t, msg::ControlStatus> control_;
  std::map<uint64_t, msg::IkStatus> ik_;
  std::map<uint64_t, msg::TaskState> tasks_;
  std::map<uint64_t, uint64_t> task_seq_;  // per task-state writer: the last sequence number
  uint64_t task_seq_gaps_ = 0;
  uint64_t truth_seq_ = kNoTick;
  uint64_t truth_seq_gaps_ = 0;
  uint64_t first_clock_tick_ = kNoTick;
  uint64_t last_clock_tick_ = kNoTick;
  uint64_t contiguous_ = kNoTick;
  std::array<uint32_t, hfv::msg::kMaxSpots> last_status_{};
  uint32_t last_phase_ = 0;
  bool ended_ = false;
  uint64_t end_task_tick_ = 0;
  uint32_t end_phase_ = 0;
};

}  // namespace hfv::evaluate_service
