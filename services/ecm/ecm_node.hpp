// hfv-ecm: moves the endoscope (ECM) to keep the work in view. Per tick, common/ecm's EcmViewLaw turns the tool's
// four landmark pixels (hfv/features, or projected from PSM1/measured_cp where the image lost them), the target
// quartet's four spheres (hfv/spot_targets, entry TARGET_QUARTET: its spot frame in C and the plate corners give
// their image points, its position's z the target's depth), the contact flag (PSM1/body/measured_cf) and the
// measured ECM joints (ECM/measured_js) into ECM/servo_jp: joint targets for the end of the tick, within the law's
// caps (ecm_view.velocity_max x tick) and acceleration limits. Parameters: the config's ecm_view block
// (model::MakeEcmViewLawParams). Frames and units: C the camera (OpenCV optical), joints [rad, rad, m, rad]
// (yaw, pitch, insertion, roll) in entries 0-3 of JointCommand.position, the rest 0.
//
// Inputs: features count only when valid (all four found) and finite; their s_px are centred on the principal
//   point, the law takes absolute pixels (s + (cx, cy)). A target entry counts when valid with a finite position
//   of z > 0. Contact: the filtered wrench's in_contact; an unhealthy or missing wrench counts as in contact (the
//   law then only recentres points about to leave the image).
// Safe output (docs/METHOD.md §Safety): ECM joints missing, stale (realtime: older than 3 ticks by arrival) or
//   not finite, or a law that reports invalid input -> hold: the command is the joints latched when the hold
//   began, or, with no joints ever measured, JointCommand.hold = true (no target: the sim's ECM watchdog holds).
//   Features invalid or stale are not a fault: the law holds for want of points (q_cmd = q). A hfv-ecm that joins
//   a running loop (its first tick > 0: a restart) holds the measured joints for 0.5 s of ticks before it moves.
//   If hfv-ecm dies, the sim's ECM watchdog (sim.watchdog_s) holds the ECM.
// lockstep: for each tick n of ECM/measured_js it waits for features, spot targets and wrench of tick n, and
//   publishes the command of tick n (header tick n), which the sim waits for before it advances; an input that
//   times out or has moved past n abandons the tick (counted). realtime: each new ECM joint state is stepped
//   with the newest other inputs.
// QoS classes: ECM/measured_js and hfv/features sensor, hfv/spot_targets state, PSM1/body/measured_cf sensor,
//   ECM/servo_jp command; hfv/heartbeat (service "ecm"; HOLD with the reason while holding).
// Real-time safety: the constructor allocates and throws (bad config); Step and Idle allocate nothing.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <cstdint>
#include <vector>

#include "camera/pinhole.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "ecm/view_law.hpp"
#include "model/model.hpp"
#include "service/component.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"

namespace hfv::ecm_service {

namespace msg = hfv::msg;

/// hfv-ecm as a component (service/component.hpp): configure in the constructor, run by service::RunComponent.
class EcmNode final : public hfv::service::Component {
 public:
  /// Throws std::runtime_error when the config's ecm_view is absent or not enabled (nothing to do: exit 1), and
  /// config::ConfigError for a bad ecm_view value.
  explicit EcmNode(const hfv::service::Startup& startup);
  int Run();

  std::vector<hfv::service::InputPort*> Inputs() override;
  void Step(const hfv::service::StepTick& t) override;
  void Idle() override { Heartbeat(last_tick_); }
  void Deactivate(const hfv::service::DriverStats& stats) override;

 private:
  static constexpr int kMaxPoints = 8;  // the tool's four landmarks, then the target quartet's four spheres
  static constexpr double kRejoinHoldS = 0.5;  // sim time a restarted hfv-ecm holds before it moves
  // Search: out of contact with no target quartet for kSearchAfterS, the view widens: the insertion backs out at
  // kSearchSpeedFraction of its cap (under the acceleration limit) while the law has nothing else to do, until a
  // target is seen or the insertion reaches its lower limit; then the depth term brings the working distance back.
  static constexpr double kSearchAfterS = 1.0;
  static constexpr double kSearchSpeedFraction = 0.5;
  // The search's command from the law's (q_cmd = q on a hold): the insertion moved out; true while it searches.
  bool Search(const ecm::Vec4& q, bool target_seen, bool in_contact, const ecm::EcmViewOutcome& out,
              ecm::Vec4* q_cmd);
  uint64_t ticks_without_target_ = 0;
  double search_speed_ = 0.0;  // the insertion's outward speed now [m/s]
  bool searching_ = false;

  // The law's points from the features and the spot targets; returns their count (valid or not).
  int GatherPoints(bool* target_depth_known, double* target_depth_m);
  bool InContact() const;
  // The joints latched when the hold began (latched now if not holding), with the reason; false: none known.
  bool HoldCommand(uint32_t reason, ecm::Vec4* q_cmd);
  void Publish(uint64_t tick, int64_t stamp, const ecm::Vec4& q_cmd, bool hold_flag);
  void LogMode(uint64_t tick, const ecm::EcmViewOutcome& out);
  void Heartbeat(uint64_t tick);

  const hfv::service::Startup& startup_;
  bool lockstep_;
  hfv::model::Scene scene_;
  ecm::EcmViewLaw law_;
  hfv::camera::PinholeCamera camera_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Writer<msg::JointCommandPubSubType> command_writer_;
  hfv::dds::Reader<msg::JointStatePubSubType> js_reader_;
  hfv::dds::Reader<msg::FeaturesPubSubType> features_reader_;
  hfv::dds::Reader<msg::SpotTargetsPubSubType> spots_reader_;
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> wrench_reader_;
  hfv::dds::Reader<msg::CartesianPosePubSubType> tool_reader_;
  hfv::service::Input<msg::JointStatePubSubType> js_in_;
  hfv::service::Input<msg::FeaturesPubSubType> features_in_;
  hfv::service::Input<msg::SpotTargetsPubSubType> spots_in_;
  hfv::service::Input<msg::FilteredWrenchPubSubType> wrench_in_;
  hfv::service::Input<msg::CartesianPosePubSubType> tool_in_;  // PSM1/measured_cp: the tool where the image lost it
  hfv::kinematics::ChainData ecm_chain_;
  // The tool's four landmarks projected from the PSM's pose and the told camera pose (features lost); false: none.
  bool ToolFromKinematics(const ecm::Vec4& q);
  std::array<ecm::ImagePoint, kMaxPoints> points_{};
  uint64_t rejoin_hold_ticks_;
  uint64_t rejoin_until_ = 0;  // ticks before this one hold (a restart); 0: none
  bool holding_ = false;       // the node's own hold (not the law's)
  uint32_t hold_reason_ = msg::HOLD_NONE;
  ecm::Vec4 q_hold_ = ecm::Vec4::Zero();
  bool have_q_ = false;                  // q_last_ holds measured joints
  ecm::Vec4 q_last_ = ecm::Vec4::Zero();  // the last finite, fresh ECM joints
  ecm::EcmViewMode last_mode_ = ecm::EcmViewMode::kInvalidInput;  // for the log of mode changes
  bool logged_mode_ = false;
  uint64_t ticks_ = 0, last_tick_ = 0, holds_ = 0, moving_ticks_ = 0;
};

}  // namespace hfv::ecm_service
