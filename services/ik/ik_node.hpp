// hfv-ik: joint targets from tool targets. Solves each tick's target (PSM1/servo_cp, X_RT in R) from the
// measured joints (PSM1/measured_js) with common/ik: to convergence (ik.mode CONVERGE) or with the report's one
// scaled step (SINGLE_STEP, parity profile); joint limits and the per-tick velocity caps are enforced inside
// the solver. Publishes PSM1/servo_jp (JointCommand) and PSM1/ik_status (IkStatus) with the tick of its inputs.
//
// Safe output (docs/METHOD.md §Safety): an invalid or non-finite target, an unreachable or non-converged solve, or
// stale inputs -> hold: the joint command is the joint vector latched when the hold began (the sim keeps servoing to
// it), and the status says why. An hfv-ik that joins a running loop (its first tick > 0: a restart) holds the
// measured joints for its first 0.5 s of ticks (HOLD_STARTUP) before it commands any solve.
//
// lockstep: for each tick n of PSM1/measured_js, waits for the target and the directive (for the jaw) of tick
//   n; if another input has already moved past n, the tick is abandoned (counted).
// realtime: solves each new target with the newest joint state (hfv/joint_state_tick: PSM1/measured_js once a
//   tick, not its 1 kHz stream); joint state or directive older than
//   3 ticks of wall time -> hold (HOLD_STALE_INPUT).
// QoS classes: PSM1/servo_cp and hfv/directive command, PSM1/measured_js sensor; PSM1/servo_jp command (rad, the
// insertion in m, the jaw in rad), PSM1/ik_status status (residuals in m and rad), hfv/heartbeat (service "ik").
// lockstep: it waits for its endpoints to match first (120 s wall, else exit 1).
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <cstdint>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "ik/ik.hpp"
#include "ik/ik_hold.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/model.hpp"
#include "service/component.hpp"
#include "service/heartbeat.hpp"
#include "service/one_writer.hpp"
#include "service/service.hpp"

namespace hfv::ik_service {

namespace msg = hfv::msg;

/// hfv-ik as a component (service/component.hpp): configure in the constructor, run by service::RunComponent.
class IkNode final : public hfv::service::Component {
 public:
  explicit IkNode(const hfv::service::Startup& startup);
  int Run();

  std::vector<hfv::service::InputPort*> Inputs() override;
  void Step(const hfv::service::StepTick& t) override;
  void Idle() override { Heartbeat(last_tick_); }
  void Deactivate(const hfv::service::DriverStats& stats) override;

 private:
  void Heartbeat(uint64_t tick);

  const hfv::service::Startup& startup_;
  bool lockstep_;
  hfv::model::Scene scene_;
  hfv::ik::IkWorkspace workspace_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Writer<msg::JointCommandPubSubType> command_writer_;
  hfv::dds::Writer<msg::IkStatusPubSubType> status_writer_;
  hfv::dds::Reader<msg::CartesianPosePubSubType> target_reader_;
  hfv::dds::Reader<msg::JointStatePubSubType> js_reader_;
  hfv::dds::Reader<msg::DirectivePubSubType> directive_reader_;
  // Inputs(): lockstep steps each tick of the measured joints with the target and the directive of that tick;
  // realtime each new target with the newest joints (stale after 3 ticks) and directive.
  hfv::service::Input<msg::JointStatePubSubType> js_in_;
  hfv::service::Input<msg::CartesianPosePubSubType> target_in_;
  hfv::service::Input<msg::DirectivePubSubType> directive_in_;
  hfv::service::OneWriterGuard writers_;  // one controller, one supervisor
  static constexpr double kRejoinHoldS = 0.5;  // sim time a restarted ik holds before its first solve
  hfv::ik::IkHold hold_;
  hfv::kinematics::JointVector q_seed_, q_out_;
  double jaw_ = 0.0;
  uint64_t ticks_ = 0, last_tick_ = 0;
};

}  // namespace hfv::ik_service
