// hfv-controller: the hybrid force-vision law (mode 1, servo), the home-pose law (mode 0), the retract move and
// the hold, with per-tick step limits, from the camera frame to the RCM frame (docs/METHOD.md §Law).
//
// Per tick n (lockstep: every input of tick n; realtime: each new feature set with the newest other inputs):
//   X_RT   = FK(measured joints)                             current tool pose in R
//   SERVO  HybridLaw: s, Z from hfv/features; f_S from PSM1/body/measured_cf; the directive's spot frame as the
//          camera estimates it (hfv/spot_targets), its normal refined in contact from the force
//          (control/spot_frame.hpp): the orientation target and s_d, Z_d both follow that one estimate. X_RC: as told (ecm.told_camera_error),
//          corrected once the plate height is learned (control/marker_height.hpp); with a moving endoscope
//          (ecm_view.enabled) carried to each tick's image by ECM/measured_cp of that tick. Told no surface, spot pose or
//          normal. What it does for the camera's view (plate roll, stepping aside, turn rate, touch depth):
//          docs/ARCHITECTURE.md, "The controller and the IK".
//   HOME   HomeLaw toward the home pose.     RETRACT  HomeLaw toward the pose latched at its start lifted by
//          task.retract_height_m along -z_T (out of the skin).   HOLD  the pose latched when the hold began.
// Writes PSM1/servo_cp (CartesianPose X_RT target; valid = false while holding) and hfv/control_status.
// Safe output (docs/METHOD.md §Safety): features invalid, spot target invalid, force unhealthy, a non-finite input, a
// bad law status or (realtime) an input older than 3 ticks -> hold, with the reason in the status.
//
// Reads (QoS class of configs/dds/hfv_profiles.xml): hfv/features (sensor: s in px, depths in m, in C),
//   hfv/spot_targets (state), PSM1/body/measured_cf (sensor: N and N m in S, with healthy), PSM1/measured_js
//   (sensor: rad, the insertion in m; realtime: hfv/joint_state_tick, the same once a tick), hfv/directive
//   (command), with a moving endoscope ECM/measured_cp (sensor:
//   X_EC; lockstep: of the tick; realtime: of the features' tick, or a tick next to it). Writes PSM1/servo_cp (command QoS; m and a unit
//   quaternion), hfv/control_status (status) and hfv/heartbeat (service "controller"; HOLD while holding).
// lockstep: after its endpoints have matched (120 s wall, else exit 1) it serves each tick n of PSM1/measured_js
//   once every other input of tick n is in, waiting up to sim.lockstep_wall_timeout_s for each; an input that
//   times out or has moved past n abandons the tick (counted, no output). realtime: no handshake; each new
//   feature set is served with the newest other inputs, judged stale by arrival time.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "control/controller_hold.hpp"
#include "control/home_law.hpp"
#include "control/hybrid_law.hpp"
#include "control/marker_height.hpp"
#include "control/plate_roll.hpp"
#include "control/spot_frame.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "kinematics/dh_chain.hpp"
#include "model/model.hpp"
#include "service/component.hpp"
#include "service/heartbeat.hpp"
#include "service/one_writer.hpp"
#include "service/service.hpp"

namespace hfv::controller_service {

namespace msg = hfv::msg;
using hfv::frames::Pose;
using hfv::frames::Vec3;

/// hfv-controller as a component (service/component.hpp): configure in the constructor, run by
/// service::RunComponent.
class ControllerNode final : public hfv::service::Component {
 public:
  explicit ControllerNode(const hfv::service::Startup& startup);
  int Run();

  std::vector<hfv::service::InputPort*> Inputs() override;
  void Step(const hfv::service::StepTick& t) override;
  void Idle() override { Heartbeat(last_tick_); }
  void Deactivate(const hfv::service::DriverStats& stats) override;

 private:
  // One tick's inputs, as the ports hold them for the step.
  struct TickInputs {
    const msg::JointState& js;
    const msg::Features& features;
    const msg::SpotTargets& spots;
    const msg::FilteredWrench& wrench;
    const msg::Directive& directive;
    bool have_features, have_spots, have_wrench, have_directive;
    uint32_t stale_reason;
  };

  struct Outcome {
    Pose X_RT_target = Pose::Identity();
    bool holding = false;
    uint32_t hold_reason = msg::HOLD_NONE;
    uint32_t mode = msg::MODE_HOLD;
    long spot = -1;
    double servo_error = 0.0, image_error = 0.0, force_error = 0.0, force = 0.0;
    double position_error = 0.0, rotation_error = 0.0;
    bool contact = false, saturated = false, converged = false;
  };

  // The outcome of a hold with `reason` at the latched pose. A law that returns it asks to hold; Decide latches.
  Outcome Hold(uint32_t reason);
  // The tick's hold decision (control/controller_hold.hpp) on the law's outcome; X_RT: the measured tool pose.
  Outcome Decide(Outcome o, const std::optional<Pose>& X_RT, uint32_t stale_reason, bool foreign_writer,
                 uint32_t mode);
  void Process(uint64_t n, int64_t stamp, const TickInputs& in);
  Outcome ServeHome(uint32_t mode, const Pose& X_RT);
  static hfv::control::MarkerHeightParams MarkerHeightParamsFor(const hfv::model::Scene& scene);
  void LearnMarkerHeight(const Pose& X_RT, const TickInputs& in);
  bool CalibrationPending() const;
  // Asks for the plate height's fit (every kMarkerSolveEverySamples new samples); SolveMarkerHeight runs it
  // after the tick's target is sent, so that its result applies from the next tick.
  void RequestMarkerSolve(long spot);
  void SolveMarkerHeight();
  // The tick: everything up to the target and the status sent.
  void Serve(const hfv::service::StepTick& t);
  Outcome Servo(const Pose& X_RT, long spot, const TickInputs& in);
  const msg::SpotTarget* FindTarget(long spot, const TickInputs& in);
  Outcome AwaitEstimate(const Pose& X_RT, long spot);
  Vec3 NormalToUse(const Pose& X_RT, const Eigen::Matrix3d& R_RC, const Vec3& z_C, const TickInputs& in);
  Pose DepthFromTouch(const Pose& X_RT, const Pose& X_CS, const Vec3& n_R, Pose X_CS_refined);
  Outcome StepHybrid(const Pose& X_RT, const Pose& X_CS, const Pose& X_CS_refined, const Vec3& n_R,
                     const hfv::camera::Features& s_d, const hfv::camera::Depths& Z_d, const TickInputs& in);
  void ChooseRoll(long spot, const Pose& X_CS, const msg::JointState& js);
  void Publish(uint64_t n, int64_t stamp, const Outcome& o, const TickInputs& in);
  void Heartbeat(uint64_t tick);

  const hfv::service::Startup& startup_;
  int path_priority_ = 0;  // once the target is sent: the priority the step ends back at (service::LeaveThePath)
  bool lockstep_;
  hfv::model::Scene scene_;
  hfv::control::HybridLaw hybrid_;
  hfv::control::HomeLaw home_;
  hfv::camera::PinholeCamera camera_;
  hfv::control::NormalRefiner refiner_;
  hfv::control::MarkerHeightEstimator marker_height_;
  Pose X_RC_;  // the camera pose in R at the ECM's start joints: the told one, corrected with the learned plate height
  // The camera pose in R of this tick's image, which the law uses: X_RC_ itself with a fixed endoscope, else X_RC_
  // carried by the ECM's encoders (X_C0C_: this tick's camera in the start one, from ECM/measured_cp).
  Pose X_RC_tick_;
  Pose X_C0C_ = Pose::Identity();
  // X_RC_tick_ for the features of tick `tick`; false without a valid pose of that tick (the tick holds).
  bool CameraPoseOfTick(uint64_t tick);
  // Realtime: the recent camera poses by tick (ECM/measured_cp drained each step), so that features are turned
  // with the pose of their own image's tick, not the newest.
  struct TickPose {
    uint64_t tick = 0;
    Pose X_EC = Pose::Identity();
  };
  static constexpr size_t kPoseRing = 32;
  std::array<TickPose, kPoseRing> pose_ring_{};
  size_t poses_ = 0;
  bool FindPose(uint64_t tick, Pose* X_EC);
  hfv::control::SpotPattern pattern_;  // its plate height: the told one, or the learned one (SolveMarkerHeight)
  double marker_accept_sigma_m_ = 0.0;  // controller.marker_height_accept_sigma_m; 0: keep the told height
  Pose last_marker_sample_ = Pose::Identity();
  bool have_marker_sample_ = false;
  bool marker_height_learned_ = false;
  int marker_samples_since_solve_ = 0;
  bool marker_solve_due_ = false;  // RequestMarkerSolve: a fit after this tick's target, for `marker_solve_spot_`
  long marker_solve_spot_ = -1;
  static constexpr double kMarkerSampleMoveM = 0.0005;                 // a new sample after 0.5 mm
  static constexpr double kMarkerSampleTurnRad = 0.3 * M_PI / 180.0;  // or 0.3 degrees of the tool axis
  static constexpr int kMarkerSolveEverySamples = 4;
  static constexpr double kMarkerMaxChangeM = 0.003;
  // The tilts about the tip at the end of the first home move (about tool x and y, each way).
  inline static const std::array<Vec3, 4> kCalibrationTilts = {Vec3::UnitX(), -Vec3::UnitX(), Vec3::UnitY(),
                                                               -Vec3::UnitY()};
  static constexpr double kCalibrationTiltRad = 8.0 * M_PI / 180.0;
  size_t calibration_step_ = 0;
  hfv::control::PlateRollParams roll_params_;
  bool choose_roll_ = true;  // features from the image: choose the plate's roll (ORACLE: the spot frame's own)
  // The roll each spot was last served with (NaN: not yet), and whether its plate was lost with it: a retry of
  // such a spot avoids that roll.
  std::array<double, msg::kMaxSpots> roll_tried_ = MakeNanArray();
  std::array<bool, msg::kMaxSpots> plate_lost_{};
  static std::array<double, msg::kMaxSpots> MakeNanArray();
  bool have_roll_ = false;  // roll_rad_ is chosen for the current spot
  double roll_rad_ = 0.0;   // the plate's roll about the spot normal (control/plate_roll.hpp)
  Vec3 normal_camera_R_ = -Vec3::UnitZ();
  double normal_sigma_rad_ = 0.0;
  Vec3 last_tip_R_ = Vec3::Zero();
  bool have_last_tip_ = false;
  bool estimate_accepted_ = false;  // the directive's spot has a frame estimate from an image after its directive
  uint64_t spot_since_tick_ = 0;    // tick of the first directive naming the current spot
  Pose X_spot_start_ = Pose::Identity();
  uint64_t estimate_wait_ticks_ = 30;  // how long a new spot waits for its estimate before stepping aside
  static constexpr double kLookAsideM = 0.015;  // the step aside: a quartet's half width, the shaft's, a margin
  double line_of_sight_w_ = 0.0;  // the line of sight's weight in this attempt's approach (latched at contact)
  bool have_touch_ = false;  // the tip touched the skin in this attempt, at touch_R_
  Vec3 touch_R_ = Vec3::Zero();
  int touch_ticks_ = 0;
  static constexpr int kTouchBlendTicks = 30;        // 1 s
  static constexpr double kTouchMaxMoveM = 0.003;    // a larger move is not a depth error: keep the camera's
  static constexpr double kTouchTrustRad = 6.0 * M_PI / 180.0;  // beyond the camera's usual error and the calibration's
  static constexpr double kTouchRampRad = 3.0 * M_PI / 180.0;
  Vec3 normal_used_R_ = -Vec3::UnitZ();
  bool have_normal_used_ = false;
  static constexpr double kMaxTurnInContactRad = 0.6 * M_PI / 180.0;  // 18 degrees a second
  double trust_touch_ = 0.0;  // how far the touch's depth replaces the camera's in this attempt, 0..1
  hfv::control::HybridState state_;
  hfv::kinematics::ChainData chain_;
  hfv::dds::Participant participant_;
  hfv::service::HeartbeatPublisher heartbeat_;
  hfv::dds::Writer<msg::CartesianPosePubSubType> target_writer_;
  hfv::dds::Writer<msg::ControlStatusPubSubType> status_writer_;
  hfv::dds::Reader<msg::FeaturesPubSubType> features_reader_;
  hfv::dds::Reader<msg::SpotTargetsPubSubType> spots_reader_;
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> wrench_reader_;
  hfv::dds::Reader<msg::JointStatePubSubType> js_reader_;
  hfv::dds::Reader<msg::DirectivePubSubType> directive_reader_;
  std::unique_ptr<hfv::dds::Reader<msg::CartesianPosePubSubType>> ecm_cp_reader_;  // a moving endoscope only
  // Inputs(): lockstep steps each tick of the measured joints with the other inputs of that tick; realtime each
  // new feature set with the newest other inputs (the joints and the wrench stale after 3 ticks).
  hfv::service::Input<msg::JointStatePubSubType> js_in_;
  hfv::service::Input<msg::FeaturesPubSubType> features_in_;
  hfv::service::Input<msg::SpotTargetsPubSubType> spots_in_;
  hfv::service::Input<msg::FilteredWrenchPubSubType> wrench_in_;
  hfv::service::Input<msg::DirectivePubSubType> directive_in_;
  // A moving endoscope in lockstep only: the pose is an input of the tick (realtime: pose_ring_).
  std::unique_ptr<hfv::service::Input<msg::CartesianPosePubSubType>> ecm_cp_in_;
  hfv::service::OneWriterGuard writers_;  // one supervisor
  double servo_threshold_px_ = 0.3, retract_height_m_ = 0.02, home_tol_m_ = 1e-4, home_tol_rad_ = 1e-3, f_d_ = 0.5;
  double position_tolerance_m_ = 0.0;  // task.position_tolerance_m: 0 off
  hfv::control::ControllerHold hold_;  // the hold latch and the directive of the tick before
  Pose X_retract_goal_ = Pose::Identity();
  uint64_t ticks_ = 0, last_tick_ = 0;
};

}  // namespace hfv::controller_service
