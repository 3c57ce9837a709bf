// hfv-sim as a process: the Bullet world (world.hpp), the endoscope frames (frame_pipeline.hpp: scene_view.hpp
// and render/render.hpp) and the DDS topics around them, in the two clock modes of docs/METHOD.md §Tick.
//
// lockstep (deterministic): the sim owns the clock. For tick n = 0, 1, ...:
//   1. publish state(n), all with header tick n: hfv/clock, PSM1/measured_js, PSM1/measured_cp, PSM1/raw_cf
//      (the true contact wrench samples of the steps that led to state n, one batched message), ECM/image_raw
//      (from the camera pose of state n), ECM/measured_js, ECM/measured_cp, hfv/ground_truth, hfv/sim_status,
//      hfv/heartbeat;
//   2. wait for PSM1/servo_jp with header tick n (commands of an earlier tick are dropped and counted);
//   3. apply it (the setpoint is interpolated across the tick's physics steps) and run steps_per_tick steps;
//   the ECM (ecm_servo.hpp) likewise: while an ECM/servo_jp writer is matched, the sim waits (within the same
//   wall budget) for its command of tick n and moves the ECM toward it over the same steps; with none matched
//   it waits for nothing and the ECM stays where it is (a commander that stops deletes its writer, or the sim
//   waits the wall timeout once and then takes ECM commands only as they come).
//   If the command does not come within sim.lockstep_wall_timeout_s of wall time, the tick runs without one
//   (the command watchdog then holds the latched pose once sim.watchdog_s of sim time has passed), and the
//   sim keeps advancing sim time at wall pace (one tick per tick period) until a command of the current tick
//   arrives, so a fault is visible in sim time. Before tick 0 it waits for the heartbeats of the services
//   named by --await (state other than STARTING) and for its matching endpoints, so nobody misses tick 0
//   (service/start_gate.hpp).
// realtime: free-running on CLOCK_MONOTONIC: physics and PSM1/measured_js at 1 / physics_step_s, the raw
//   wrench, hfv/joint_state_tick (the joints once a tick, for the controller and ik) and the ECM's state per
//   tick, the camera at camera.rate_hz; the newest command (PSM's, ECM's) is
//   applied when it arrives.
//   After a stall (e.g. SIGSTOP) the schedule restarts from now (the clock slips, counted) instead of
//   bursting to catch up.
//
// Stamps: lockstep header.stamp_ns = sim time; realtime = CLOCK_MONOTONIC (steady_clock) at publication.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "metrics/latency_histogram.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"
#include "sim/ecm_servo.hpp"
#include "sim/frame_pipeline.hpp"
#include "sim/scene_view.hpp"
#include "sim/world.hpp"

namespace hfv::sim {

struct SimRunOptions {
  std::vector<std::string> await_services;  ///< lockstep: heartbeats to wait for before tick 0
  double await_timeout_s = 120.0;           ///< give up (exit 1) if they are not all there by then
  std::int64_t max_ticks = -1;              ///< stop after this many ticks (-1: run until SIGINT/SIGTERM)
  bool publish_images = true;
};

/// Builds everything from the resolved config (throws config::ConfigError / std::invalid_argument /
/// dds::DdsError at start) and runs until stopped or max_ticks. Returns the process exit code.
int RunSim(const service::Startup& startup, const SimRunOptions& options);

/// The process around the World: its participant and endpoints, the two clock loops, the one-commander latch,
/// and the publication of each tick's state. Built and run by RunSim; `startup` must outlive it.
class SimNode {
 public:
  SimNode(const service::Startup& startup, const SimRunOptions& options);
  /// Runs until stopped or max_ticks; returns the process exit code.
  int Run();

 private:
  using Clock = std::chrono::steady_clock;

  // Lockstep: sim time; realtime: the steady clock [ns].
  std::int64_t StampNs() const;
  // The lockstep start gate: the awaited services' heartbeats and the endpoints they need matched.
  bool AwaitStart();

  // ----- lockstep -----
  void RunLockstep();
  void ApplyCommand(const hfv::msg::JointCommand& cmd);

  // ----- one commander -----
  // Whether a PSM1/servo_jp sample comes from the commander. The first writer whose command is usable (`usable`:
  // of the current tick in lockstep) is latched, by GUID. The latch is released when that writer is no longer
  // matched (its process ended) or has gone silent long enough for the watchdog to hold the arm (a restarted
  // hfv-ik then re-enters through the hold); never while held for a refused writer. A sample of any other
  // writer is refused and counted, and the arm is held (SIM_HOLD_FOREIGN_COMMANDER, the writer named in
  // hfv/sim_status) until the operator clears it (OPERATOR_CLEAR_COMMANDER on hfv/operator).
  bool FromCommander(const hfv::dds::ReceiveInfo& info, bool usable);
  // hfv/operator: OPERATOR_CLEAR_COMMANDER newer than the hold ends a foreign-commander hold and releases the
  // latch (the next usable command's writer is latched). Other actions are the supervisor's.
  void TakeOperatorRequests();

  // ----- the endoscope -----
  // Lockstep: the ECM's command of tick n (waited for while an ECM/servo_jp writer is matched, until `until`),
  // then the ECM's steps of the tick.
  void TickEcm(Clock::time_point until);
  // Through the ECM's guard; a rejected one is logged. hold = true: no new target.
  void ApplyEcmCommand(const hfv::msg::JointCommand& cmd);
  // ECM/servo_jp has one commander (dds::Reader::AcceptOneWriter): a second writer's sample holds the ECM until
  // the operator clears it (OPERATOR_CLEAR_COMMANDER, as for PSM1/servo_jp).
  void CheckEcmCommander();
  void PublishEcm(std::int64_t stamp);

  // ----- landmark colours -----
  void ApplyColours(const hfv::msg::LandmarkColours& c);
  // Realtime: the newest colours.
  void UpdateColours();
  // Lockstep: the image of tick n shows the colours the supervisor decided at tick n-1 (it publishes them with
  // directive(n-1), so they exist before command(n-1) does), whatever their delivery delay: two runs render the
  // same images. Without a supervisor (no colours writer matched), or while timed out, the sim does not wait.
  void AwaitColours(Clock::time_point until);

  // ----- realtime -----
  void RunRealtime();
  // Achieved rates and the image -> command latency of a realtime run (read by deploy/bench from the log).
  void PrintRealtimeRates() const;

  // ----- publication -----
  void FillJointState(const JointState& j, std::int64_t stamp, hfv::msg::JointState* out) const;
  void PublishJointState(const JointState& j);
  void PublishTick(bool image);
  void PublishTruth(std::int64_t stamp, std::uint32_t count, const double* normals);
  void PublishStatus(std::int64_t stamp);

  const service::Startup& startup_;
  SimRunOptions options_;
  bool lockstep_;
  model::Scene scene_;
  World world_;
  EcmServo ecm_;
  SceneView view_;
  hfv::dds::Participant participant_;
  service::HeartbeatPublisher heartbeat_;
  hfv::dds::Writer<hfv::msg::ClockPubSubType> clock_writer_;
  hfv::dds::Writer<hfv::msg::JointStatePubSubType> js_writer_;
  std::unique_ptr<hfv::dds::Writer<hfv::msg::JointStatePubSubType>> js_tick_writer_;  // realtime only
  hfv::dds::Writer<hfv::msg::CartesianPosePubSubType> cp_writer_;
  hfv::dds::Writer<hfv::msg::RawWrenchPubSubType> wrench_writer_;
  hfv::dds::Writer<hfv::msg::CameraImagePubSubType> image_writer_;
  hfv::dds::Writer<hfv::msg::GroundTruthPubSubType> truth_writer_;
  hfv::dds::Writer<hfv::msg::SimStatusPubSubType> status_writer_;
  hfv::dds::Writer<hfv::msg::JointStatePubSubType> ecm_js_writer_;
  hfv::dds::Writer<hfv::msg::CartesianPosePubSubType> ecm_cp_writer_;
  hfv::dds::Reader<hfv::msg::JointCommandPubSubType> command_reader_;
  hfv::dds::Reader<hfv::msg::LandmarkColoursPubSubType> colours_reader_;
  hfv::dds::Reader<hfv::msg::OperatorCommandPubSubType> operator_reader_;
  hfv::dds::Reader<hfv::msg::JointCommandPubSubType> ecm_reader_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::HeartbeatPubSubType>> heartbeat_reader_;  // lockstep start gate only
  FramePipeline frames_;
  // One commander (FromCommander): the latched writer of PSM1/servo_jp, and the hold for a refused one.
  bool commander_latched_ = false;
  std::uint64_t commander_ = 0;
  std::string commander_name_;  // dds::WriterName of the latched commander, taken when it was latched
  bool foreign_hold_ = false;
  std::uint64_t commands_foreign_ = 0;
  std::uint64_t operator_last_id_ = 0, operator_id_at_hold_ = 0;
  int operator_poll_ = 0;
  // The ECM's commands: lockstep timed out (no waiting until the next one), stale, the foreign-writer hold, and
  // the number of matched writers seen last (a rise after tick 0 is a commander joining the running loop).
  bool ecm_timed_out_ = false;
  int ecm_matched_seen_ = 0;
  std::uint64_t ecm_commands_stale_ = 0, ecm_timeouts_ = 0, ecm_foreign_seen_ = 0, ecm_id_at_hold_ = 0;
  bool ecm_foreign_hold_ = false;
  std::int64_t colours_tick_ = -1;  // tick of the colours applied last
  std::uint64_t colours_late_ = 0;  // lockstep: colours of tick n-1 not there within the wall timeout

  int steps_per_tick_ = 33;
  double step_s_ = 1e-3, tick_s_ = 0.033;
  std::uint64_t tick_ = 0;
  bool timed_out_ = false;
  bool requested_hold_ = false;
  std::uint64_t commands_stale_ = 0, lockstep_timeouts_ = 0, realtime_slips_ = 0;
  std::uint64_t force_limited_logged_ = 0;  // force-guard cuts at the last log line
  Clock::time_point wall_start_ = Clock::now();
  SpotStatus spot_status_{};
  std::array<Wrench, hfv::msg::kMaxWrenchSamples> rt_wrench_{};
  std::array<double, hfv::msg::kMaxWrenchSamples> rt_normal_{};
  int rt_samples_ = 0;
  std::uint64_t rt_steps_ = 0, rt_commands_ = 0, rt_commands_without_image_ = 0;
  metrics::LatencyHistogram image_to_command_;  // realtime: image stamp -> the step applying its command
  hfv::msg::Clock clock_;
  hfv::msg::JointState js_, js_tick_;
  hfv::msg::CartesianPose cp_;
  hfv::msg::JointState ecm_js_;
  hfv::msg::CartesianPose ecm_cp_;
  hfv::msg::RawWrench wrench_;
  hfv::msg::GroundTruth truth_;
  hfv::msg::SimStatus status_;
};

}  // namespace hfv::sim
