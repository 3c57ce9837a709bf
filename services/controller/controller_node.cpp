#include "controller_node.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/heartbeat_monitor.hpp"
#include "service/log.hpp"

namespace hfv::controller_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using SteadyClock = std::chrono::steady_clock;
using namespace std::chrono_literals;

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(SteadyClock::now().time_since_epoch()).count();
}

template <class A>
bool Finite(const A& a) {
  for (double v : a) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

}  // namespace

ControllerNode::ControllerNode(const hfv::service::Startup& startup)
    : startup_(startup),
      lockstep_(startup.clock_mode == "lockstep"),
      scene_(startup.config),
      hybrid_(scene_.hybrid, scene_.intrinsics),
      home_(scene_.home),
      camera_(scene_.intrinsics),
      refiner_(hfv::control::NormalRefinerParams{}),
      marker_height_(MarkerHeightParamsFor(scene_), scene_.X_RC_told.inverse(), scene_.landmarks.corners_P),
      X_RC_(scene_.X_RC_told),
      X_RC_tick_(scene_.X_RC_told),
      chain_(scene_.psm),
      participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-controller")),
      heartbeat_(participant_, "controller"),
      target_writer_(participant_, topics::kServoCp),
      status_writer_(participant_, topics::kControlStatus),
      features_reader_(participant_, topics::kFeatures, 256),
      spots_reader_(participant_, topics::kSpotTargets, 256),
      wrench_reader_(participant_, topics::kMeasuredCf, 256),
      js_reader_(participant_, topics::TickJointState(lockstep_), lockstep_ ? 256 : 4),
      directive_reader_(participant_, topics::kDirective, 256),
      ecm_cp_reader_(scene_.ecm_moves ? std::make_unique<hfv::dds::Reader<msg::CartesianPosePubSubType>>(
                                            participant_, topics::kEcmMeasuredCp, lockstep_ ? 256 : 64)
                                      : nullptr),
      js_in_(js_reader_, topics::TickJointState(lockstep_).name),
      features_in_(features_reader_, topics::kFeatures),
      spots_in_(spots_reader_, topics::kSpotTargets),
      wrench_in_(wrench_reader_, topics::kMeasuredCf),
      directive_in_(directive_reader_, topics::kDirective),
      ecm_cp_in_(ecm_cp_reader_ && lockstep_ ? std::make_unique<hfv::service::Input<msg::CartesianPosePubSubType>>(
                                      *ecm_cp_reader_, topics::kEcmMeasuredCp)
                                : nullptr),
      writers_(participant_, "hfv-controller"),
      hold_(scene_.X_RT_home) {
  writers_.Watch(directive_reader_, "hfv/directive");
  const auto& task = startup.config.task();
  servo_threshold_px_ = task.servo_error_threshold_px();
  position_tolerance_m_ = task.position_tolerance_m();
  retract_height_m_ = task.retract_height_m();
  home_tol_m_ = startup.config.home().position_tolerance_m();
  home_tol_rad_ = startup.config.home().orientation_tolerance_rad();
  f_d_ = task.f_d_n();
  estimate_wait_ticks_ = static_cast<uint64_t>(std::ceil(1.0 / scene_.tick_s));  // 1 s
  for (size_t i = 0; i < 4; ++i) {
    pattern_.corners_m[i] = Eigen::Vector2d(scene_.landmarks.corners_P[i].x(), scene_.landmarks.corners_P[i].y());
  }
  pattern_.sphere_radius_m = scene_.landmarks.sphere_radius_m;
  pattern_.told_marker_height_m = scene_.landmarks.told_marker_height_m;
  roll_params_.shaft_radius_m = 0.5 * startup.config.psm().shaft_diameter_m();
  // The plate's roll is chosen so that the image processing sees every plate sphere; projected (oracle)
  // features, the parity profile's, see them all anyway, and s_d stays the spot quartet's own image there.
  choose_roll_ = startup.config.features().source() != hfv::config::ORACLE;
  marker_accept_sigma_m_ = choose_roll_ ? startup.config.controller().marker_height_accept_sigma_m() : 0.0;
}

int ControllerNode::Run() {
  return hfv::service::RunComponent(
      *this, lockstep_, hfv::service::TickDriverOptions("hfv-controller", heartbeat_, startup_, scene_.tick_s, participant_));
}

std::vector<hfv::service::InputPort*> ControllerNode::Inputs() {
  std::vector<hfv::service::InputPort*> inputs = {&js_in_, &features_in_, &spots_in_, &wrench_in_, &directive_in_};
  if (!lockstep_) std::swap(inputs[0], inputs[1]);
  if (ecm_cp_in_) inputs.push_back(ecm_cp_in_.get());
  return inputs;
}

// A moving endoscope: the camera pose of the tick's image, X_RC_ carried by the ECM's motion since its start joints
// (X_C0C_ = X_EC0^-1 X_EC, the encoders'). Lockstep: ECM/measured_cp of the tick is an input; realtime: the pose of
// the features' tick from the ring. False without a valid one: the tick then holds.
bool ControllerNode::CameraPoseOfTick(uint64_t tick) {
  if (!ecm_cp_reader_) {
    X_RC_tick_ = X_RC_;
    return true;
  }
  Pose X_EC = Pose::Identity();
  if (ecm_cp_in_) {
    const msg::CartesianPose& cp = ecm_cp_in_->sample();
    if (!ecm_cp_in_->have() || !ecm_cp_in_->fresh() || !cp.valid()) return false;
    X_EC = hfv::frames::FromPositionQuaternion(cp.position_m().data(), cp.orientation_xyzw().data());
  } else if (!FindPose(tick, &X_EC)) {
    return false;
  }
  if (!hfv::frames::IsValidPose(X_EC)) return false;
  X_C0C_ = scene_.X_EC0.inverse() * X_EC;
  X_RC_tick_ = X_RC_ * X_C0C_;
  return true;
}

// Realtime: takes the queued ECM/measured_cp samples into the ring, then the pose of `tick` (the image's), or of
// a tick next to it when that one has not arrived; false when the ring holds none of them.
bool ControllerNode::FindPose(uint64_t tick, Pose* X_EC) {
  msg::CartesianPose cp;
  while (ecm_cp_reader_->Pop(cp)) {
    if (!cp.valid()) continue;
    TickPose& slot = pose_ring_[poses_++ % kPoseRing];
    slot.tick = cp.header().tick();
    slot.X_EC = hfv::frames::FromPositionQuaternion(cp.position_m().data(), cp.orientation_xyzw().data());
  }
  // That tick's pose; else a neighbour's (a tick's motion is at most the view law's caps x one tick).
  const TickPose* best = nullptr;
  for (size_t k = 0; k < std::min(poses_, kPoseRing); ++k) {
    const TickPose& p = pose_ring_[k];
    const uint64_t d = p.tick > tick ? p.tick - tick : tick - p.tick;
    if (d <= 1 && (best == nullptr || d < (best->tick > tick ? best->tick - tick : tick - best->tick))) best = &p;
  }
  if (best == nullptr) return false;
  *X_EC = best->X_EC;
  return true;
}

void ControllerNode::Deactivate(const hfv::service::DriverStats& stats) {
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-controller: stopped after %llu ticks (%llu holds, %llu abandoned ticks)\n",
               static_cast<unsigned long long>(ticks_), static_cast<unsigned long long>(hold_.holds()),
               static_cast<unsigned long long>(stats.abandoned));
}

// The plate height's fit (some 0.4 ms with a full sample ring) comes after the target is sent: it is not on the
// path from the image to the command, and what it learns applies from the next tick. In realtime everything after
// the target runs below the loop's priority (service::LeaveThePath).
void ControllerNode::Step(const hfv::service::StepTick& t) {
  Serve(t);
  if (marker_solve_due_) SolveMarkerHeight();
  hfv::service::BackOnThePath(path_priority_);
  path_priority_ = 0;
}

void ControllerNode::Serve(const hfv::service::StepTick& t) {
  // Fresh by arrival (the reader's reception time), never by the sender's stamp: hosts' clocks differ. In lockstep
  // every input is in and fresh.
  const bool js_ok = js_in_.have() && js_in_.fresh();
  const bool wrench_ok = wrench_in_.have() && wrench_in_.fresh();
  const TickInputs in{js_in_.sample(),
                      features_in_.sample(),
                      spots_in_.sample(),
                      wrench_in_.sample(),
                      directive_in_.sample(),
                      /*have_features=*/true,
                      spots_in_.have(),
                      wrench_ok,
                      directive_in_.have(),
                      !js_ok || !wrench_ok || !features_in_.fresh() ? msg::HOLD_STALE_INPUT : msg::HOLD_NONE};
  if (!js_ok) {  // realtime: no joints to serve from; the latched pose, unchanged
    Publish(t.tick, t.stamp_ns, Hold(msg::HOLD_STALE_INPUT), in);
    return;
  }
  if (!CameraPoseOfTick(features_in_.sample().header().tick())) {  // features in a camera frame not known: the latched pose
    Publish(t.tick, t.stamp_ns, Hold(msg::HOLD_STALE_INPUT), in);
    return;
  }
  Process(t.tick, t.stamp_ns, in);
}

ControllerNode::Outcome ControllerNode::Hold(uint32_t reason) {
  Outcome o;
  o.holding = true;
  o.hold_reason = reason;
  o.X_RT_target = hold_.X_hold();
  o.mode = msg::MODE_HOLD;
  return o;
}

ControllerNode::Outcome ControllerNode::Decide(Outcome o, const std::optional<Pose>& X_RT, uint32_t stale_reason,
                                               bool foreign_writer, uint32_t mode) {
  hfv::control::ControllerHoldInput h;
  h.law_holds = o.holding;
  h.law_reason = o.hold_reason;
  h.stale_reason = stale_reason;
  h.foreign_writer = foreign_writer;
  h.first_tick = ticks_ == 1;
  h.pose_known = X_RT.has_value();
  if (X_RT) h.X_RT = *X_RT;
  h.directive_mode = mode;
  const hfv::control::ControllerHoldOutcome d = hold_.Step(h);
  if (d.hold_began) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-controller: tick %llu: hold (%s)\n", static_cast<unsigned long long>(last_tick_),
                 hfv::service::HoldReasonName(d.reason));
  }
  if (d.hold_ended) {
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-controller: tick %llu: hold ends\n", static_cast<unsigned long long>(last_tick_));
  }
  if (d.holding) o = Hold(d.reason);
  o.mode = d.mode;
  return o;
}

void ControllerNode::Process(uint64_t n, int64_t stamp, const TickInputs& in) {
  if (lockstep_) hfv::service::SetLogSimTime(stamp);  // the tick's sim time in lockstep
  const bool foreign_writer = writers_.Holding(n);
  ticks_++;
  last_tick_ = n;
  // Current tool pose from the measured joints.
  const int nj = scene_.psm.NumJoints();
  hfv::kinematics::JointVector q(nj);
  for (int i = 0; i < nj; ++i) q[i] = in.js.position()[i];
  if (hfv::kinematics::ForwardKinematics(scene_.psm, q, chain_) != hfv::kinematics::KinematicsStatus::kOk) {
    Publish(n, stamp, Decide(Hold(msg::HOLD_INVALID_INPUT), std::nullopt, msg::HOLD_NONE, false, 0), in);
    return;
  }
  const Pose X_RT = chain_.X_BT;
  LearnMarkerHeight(X_RT, in);
  struct RememberTip {  // the tip's motion between ticks tells the normal refiner when the tool slides
    ControllerNode* node;
    Vec3 tip;
    ~RememberTip() {
      node->last_tip_R_ = tip;
      node->have_last_tip_ = true;
    }
  } remember_tip{this, X_RT.translation()};
  if (!in.have_directive) {
    Publish(n, stamp, Decide(Hold(msg::HOLD_STARTUP), X_RT, msg::HOLD_NONE, false, 0), in);
    return;
  }
  const uint32_t mode = in.directive.mode();
  const long spot = in.directive.target_spot();
  // A new directive: reset what belongs to the old one.
  const hfv::control::DirectiveChange change = hold_.Directive(mode, spot);
  if (change.new_attempt) {
    state_.Reset();
    have_touch_ = false;  // each attempt finds the skin anew
  }
  if (change.new_spot) {  // a retry of the same spot keeps its refined normal and its accepted estimate
    refiner_.Reset();
    have_normal_used_ = false;
    estimate_accepted_ = false;
    have_roll_ = false;
    spot_since_tick_ = n;
    X_spot_start_ = X_RT;
  }
  if (change.retract) X_retract_goal_ = X_RT * Pose(Eigen::Translation3d(0.0, 0.0, -retract_height_m_));
  Outcome o;
  if (mode == msg::MODE_HOME || mode == msg::MODE_RETRACT) {
    o = ServeHome(mode, X_RT);
  } else if (mode == msg::MODE_SERVO) {
    o = Servo(X_RT, spot, in);
  } else {
    o = Hold(msg::HOLD_DIRECTIVE);
  }
  o = Decide(o, X_RT, in.stale_reason, foreign_writer, mode);
  o.spot = spot;
  if (in.have_wrench) o.force = in.wrench.force_n()[2];
  Publish(n, stamp, o, in);
}

// HOME: the home law toward the home pose; RETRACT: toward the retract goal latched when it began.
ControllerNode::Outcome ControllerNode::ServeHome(uint32_t mode, const Pose& X_RT) {
  Outcome o;
  // When the plate height is to be learned, the first home move ends with the tool tilted about its tip to
  // each of kCalibrationTilts in turn, so that the tool axis turns in the camera's view.
  const bool calibrating = mode == msg::MODE_HOME && CalibrationPending();
  if (calibrating) RequestMarkerSolve(-1);
  Pose goal = mode == msg::MODE_HOME ? scene_.X_RT_home : X_retract_goal_;
  if (calibrating) {
    goal = scene_.X_RT_home * Eigen::AngleAxisd(kCalibrationTiltRad, kCalibrationTilts[calibration_step_]);
  }
  hfv::control::HomeOutput h;
  if (home_.Step(X_RT, goal, &h) != hfv::control::LawStatus::kOk) {
    o = Hold(msg::HOLD_INVALID_INPUT);
  } else {
    o.X_RT_target = h.X_RT_next;
    o.position_error = h.position_error_m;
    o.rotation_error = h.rotation_error_rad;
    o.saturated = h.saturated;
    const double tol = mode == msg::MODE_HOME ? home_tol_m_ : 5.0 * home_tol_m_;
    o.converged = h.position_error_m <= tol && h.rotation_error_rad <= home_tol_rad_;
    if (calibrating) {
      if (o.converged) calibration_step_++;
      o.converged = false;
    }
  }
  return o;
}

hfv::control::MarkerHeightParams ControllerNode::MarkerHeightParamsFor(const hfv::model::Scene& scene) {
  hfv::control::MarkerHeightParams p;
  p.told_height_m = scene.landmarks.told_marker_height_m;
  return p;
}

// The plate's sphere centres as hfv/features measures them (image points at their PnP depths), with the tool
// pose of the same tick, stored when the tool has moved or turned since the last sample.
void ControllerNode::LearnMarkerHeight(const Pose& X_RT, const TickInputs& in) {
  if (!(marker_accept_sigma_m_ > 0.0) || !in.have_features || !in.features.valid() || in.features.from_oracle() ||
      !Finite(in.features.s_px()) || !Finite(in.features.depth_m())) {
    return;
  }
  if (have_marker_sample_ &&
      (X_RT.translation() - last_marker_sample_.translation()).norm() < kMarkerSampleMoveM &&
      X_RT.linear().col(2).dot(last_marker_sample_.linear().col(2)) > std::cos(kMarkerSampleTurnRad)) {
    return;
  }
  std::array<Vec3, 4> centres_C;
  for (size_t j = 0; j < 4; ++j) {
    const double Z = in.features.depth_m()[j];
    centres_C[j] = Vec3(Z * in.features.s_px()[2 * j] / scene_.intrinsics.fx_px,
                        Z * in.features.s_px()[2 * j + 1] / scene_.intrinsics.fy_px, Z);
  }
  if (ecm_cp_reader_ ? marker_height_.Add(X_RT, centres_C, X_C0C_.inverse()) : marker_height_.Add(X_RT, centres_C)) {
    last_marker_sample_ = X_RT;
    have_marker_sample_ = true;
    marker_samples_since_solve_++;
  }
}

bool ControllerNode::CalibrationPending() const {
  return marker_accept_sigma_m_ > 0.0 && calibration_step_ < kCalibrationTilts.size();
}

// Before contact and in the first home move's tilts: a fit is due after every kMarkerSolveEverySamples new samples.
void ControllerNode::RequestMarkerSolve(long spot) {
  if (!(marker_accept_sigma_m_ > 0.0) || marker_samples_since_solve_ < kMarkerSolveEverySamples) return;
  marker_samples_since_solve_ = 0;
  marker_solve_due_ = true;
  marker_solve_spot_ = spot;
}

// The plate height s_d is made with becomes the learned one once it is known to
// controller.marker_height_accept_sigma_m (and within kMarkerMaxChangeM of the told one).
void ControllerNode::SolveMarkerHeight() {
  marker_solve_due_ = false;
  const long spot = marker_solve_spot_;
  hfv::control::MarkerHeightEstimate e;
  if (!marker_height_.Solve(&e)) return;
  const double told = scene_.landmarks.told_marker_height_m;
  const bool use = e.sigma_m <= marker_accept_sigma_m_ && std::abs(e.height_m - told) <= kMarkerMaxChangeM;
  if (use && !marker_height_learned_) {
    hfv::service::Logf(hfv::service::LogLevel::kInfo,
                       "hfv-controller: %s: plate height learned: %.3f mm +- %.3f (told %.3f), from %zu "
                       "samples, tool axis spread %.2f deg, camera rotation error %.2f deg\n",
                       spot < 0 ? "home" : ("spot " + std::to_string(spot)).c_str(), 1e3 * e.height_m, 1e3 * e.sigma_m, 1e3 * told, e.samples,
                       e.axis_spread_rad * 180.0 / M_PI, e.rotation_C.norm() * 180.0 / M_PI);
  }
  if (use) {
    marker_height_learned_ = true;
    pattern_.told_marker_height_m = e.height_m;
    // The same fit corrects the told camera pose (X_CR = (Exp(r) R_told, t_told + t)): with it the axis target,
    // mapped from the camera's normal into R, and the tool's tilt seen in the image agree, and the image law
    // can bring the servo error to 0 instead of leaving the told rotation error's image in it.
    Pose X_CR = scene_.X_RC_told.inverse();
    X_CR.linear() = hfv::frames::ExpSO3(e.rotation_C) * X_CR.linear();
    X_CR.translation() += e.translation_C;
    X_RC_ = X_CR.inverse();
    X_RC_tick_ = ecm_cp_reader_ ? X_RC_ * X_C0C_ : X_RC_;
  }
}

// SERVO: the hybrid law toward the spot as the camera estimates it, in named steps: the features, the spot's
// estimate (or the wait for it), the force, the normal to use, the depth from the touch, the plate's image on the
// spot, the law.
ControllerNode::Outcome ControllerNode::Servo(const Pose& X_RT, long spot, const TickInputs& in) {
  if (!in.have_features || !in.features.valid() || !Finite(in.features.s_px()) || !Finite(in.features.depth_m())) {
    // The plate lost with the roll this spot had: its retry takes another (ChooseRoll).
    if (have_roll_ && spot >= 0 && spot < static_cast<long>(msg::kMaxSpots)) plate_lost_[spot] = true;
    return Hold(msg::HOLD_FEATURES_INVALID);
  }
  const msg::SpotTarget* target = FindTarget(spot, in);
  if (target != nullptr && target->valid() &&
      (target->spot_id() != msg::TARGET_QUARTET || target->latched_tick() > spot_since_tick_)) {
    estimate_accepted_ = true;
  }
  if (!estimate_accepted_ && spot >= 0 && last_tick_ - spot_since_tick_ <= 3 * estimate_wait_ticks_) {
    return AwaitEstimate(X_RT, spot);
  }
  if (!estimate_accepted_ || target == nullptr || !target->valid() || !Finite(target->normal_C()) ||
      !Finite(target->position_C_m()) || !Finite(target->x_axis_C()) || spot < 0) {
    if (!hold_.holding()) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-controller: spot %ld: %s\n", spot,
                   target == nullptr ? "no estimate of its frame" : "its frame estimate is not valid");
    }
    return Hold(msg::HOLD_FEATURES_INVALID);
  }
  if (!in.have_wrench || !in.wrench.healthy() || !Finite(in.wrench.force_n()) || !Finite(in.wrench.torque_nm())) {
    return Hold(msg::HOLD_FORCE_UNHEALTHY);
  }
  // The spot frame as the camera estimates it (z into the skin), its normal refined by the contact force.
  const Pose X_CS = hfv::control::SpotFrameOf(
      Vec3(target->position_C_m()[0], target->position_C_m()[1], target->position_C_m()[2]),
      Vec3(target->normal_C()[0], target->normal_C()[1], target->normal_C()[2]),
      Vec3(target->x_axis_C()[0], target->x_axis_C()[1], target->x_axis_C()[2]));
  const Vec3 z_C = X_CS.linear().col(2);
  const Eigen::Matrix3d& R_RC = X_RC_tick_.linear();
  const Vec3 n_R = NormalToUse(X_RT, R_RC, z_C, in);
  normal_sigma_rad_ = target->normal_sigma_rad();
  Pose X_CS_refined = hfv::control::TiltOnto(X_CS, R_RC.transpose() * n_R);
  if (!state_.contact) {
    line_of_sight_w_ = hfv::control::LineOfSightWeight(hybrid_.params(), target->fit_residual_px());
    RequestMarkerSolve(spot);
  }
  X_CS_refined = DepthFromTouch(X_RT, X_CS, n_R, X_CS_refined);
  if (!have_roll_ && choose_roll_) ChooseRoll(spot, X_CS_refined, in.js);
  if (!have_roll_ && !choose_roll_) {
    have_roll_ = true;
    roll_rad_ = 0.0;
  }
  hfv::camera::Features s_d;
  hfv::camera::Depths Z_d;
  if (!hfv::control::PlateOnSpot(camera_, hfv::control::RollAboutZ(X_CS_refined, roll_rad_), pattern_, &s_d, &Z_d) ||
      !s_d.allFinite() || !Z_d.allFinite()) {
    return Hold(msg::HOLD_FEATURES_INVALID);
  }
  return StepHybrid(X_RT, X_CS, X_CS_refined, n_R, s_d, Z_d, in);
}

// The spot's frame estimate: the oracle's entry of that spot, else the target-coloured quartet (nullptr: none).
// Servo accepts it once an image taken after this spot's directive shows it (the image of tick n shows the
// colours of directive n - 1).
const msg::SpotTarget* ControllerNode::FindTarget(long spot, const TickInputs& in) {
  const msg::SpotTarget* target = nullptr;
  if (in.have_spots) {
    for (uint32_t i = 0; i < std::min<uint32_t>(in.spots.count(), msg::kMaxSpots); ++i) {
      const msg::SpotTarget& e = in.spots.spots()[i];
      if (static_cast<long>(e.spot_id()) == spot) target = &e;
      if (e.spot_id() == msg::TARGET_QUARTET && target == nullptr) target = &e;
    }
  }
  return target;
}

// The new target's colours are not in an image yet: stay where the spot began. If the camera still sees no target
// quartet after the wait, the instrument may stand between them: step aside, across the view
// (control/plate_roll.hpp), first to one side, then to the other.
ControllerNode::Outcome ControllerNode::AwaitEstimate(const Pose& X_RT, long spot) {
  Outcome o;
  o.X_RT_target = X_spot_start_;
  const uint64_t waited = last_tick_ - spot_since_tick_;
  if (waited > estimate_wait_ticks_) {
    const Pose aside = hfv::control::LookAsidePose(camera_, X_RC_tick_, X_spot_start_, kLookAsideM,
                                                   waited > 2 * estimate_wait_ticks_);
    hfv::control::HomeOutput h;
    if (home_.Step(X_RT, aside, &h) == hfv::control::LawStatus::kOk) o.X_RT_target = h.X_RT_next;
    if (waited == estimate_wait_ticks_ + 1 || waited == 2 * estimate_wait_ticks_ + 1) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-controller: spot %ld: no target quartet in view; stepping the tool aside\n", spot);
    }
  }
  return o;
}

// The normal the tool turns to and s_d is made with, in R: the camera's (z_C, by R_RC) refined by the contact
// force, but in contact turned toward the refined one by at most kMaxTurnInContactRad a tick (a fast turn of a
// tool pressed into the skin makes force peaks). Sets normal_camera_R_.
Vec3 ControllerNode::NormalToUse(const Pose& X_RT, const Eigen::Matrix3d& R_RC, const Vec3& z_C,
                                 const TickInputs& in) {
  const Vec3 f_on_skin_R = X_RT.linear() * Vec3(in.wrench.force_n()[0], in.wrench.force_n()[1], in.wrench.force_n()[2]);
  normal_camera_R_ = R_RC * z_C;
  const Vec3 tip_step_R = have_last_tip_ ? Vec3(X_RT.translation() - last_tip_R_) : Vec3(Vec3::Constant(NAN));
  const Vec3 n_refined_R = refiner_.Update(normal_camera_R_, f_on_skin_R, state_.contact, tip_step_R);
  if (!state_.contact || !have_normal_used_) {
    normal_used_R_ = n_refined_R;
  } else {
    normal_used_R_ = hfv::control::TurnToward(normal_used_R_, n_refined_R, kMaxTurnInContactRad);
  }
  have_normal_used_ = true;
  return normal_used_R_;
}

// After the touch, when the force says that the camera's normal was far off, the centre slides along the camera's
// line of sight onto the skin where the tip found it: the camera's depth error follows its tilt error (a quartet's
// tilt barely shows in its image, least on a curved patch whose spheres are not coplanar), and a depth error d
// places the tool d sin(view angle) off the spot. The touch's own error is the hand-eye calibration's (the tip is
// known in R, the line of sight in C), so it weighs in only from kTouchTrustRad of disagreement between the two
// normals (fully from kTouchTrustRad + kTouchRampRad; never lowered within an attempt, so that the target does not
// follow the refined normal's jitter), blended in over kTouchBlendTicks (the tool then moves in contact, so not in
// one step). Returns X_CS_refined, moved.
Pose ControllerNode::DepthFromTouch(const Pose& X_RT, const Pose& X_CS, const Vec3& n_R, Pose X_CS_refined) {
  if (state_.contact && !have_touch_) {
    have_touch_ = true;
    touch_R_ = X_RT.translation();
    touch_ticks_ = 0;
    trust_touch_ = 0.0;
  }
  if (have_touch_ && line_of_sight_w_ < 1.0) {
    const double disagree = std::acos(std::clamp(n_R.dot(normal_camera_R_), -1.0, 1.0));
    trust_touch_ = std::max(trust_touch_, std::clamp((disagree - kTouchTrustRad) / kTouchRampRad, 0.0, 1.0));
    if (trust_touch_ > 0.0) touch_ticks_ = std::min(touch_ticks_ + 1, kTouchBlendTicks);
    const Pose& X_RC = X_RC_tick_;
    const Vec3 spot_R = X_RC * X_CS.translation();
    const Vec3 moved_R = hfv::control::SpotOnTouchPlane(X_RC.translation(), spot_R, n_R, touch_R_, kTouchMaxMoveM);
    // What the line of sight already took of the camera's depth error is not corrected twice.
    const double w = (1.0 - line_of_sight_w_) * trust_touch_ * static_cast<double>(touch_ticks_) / kTouchBlendTicks;
    X_CS_refined.translation() = X_RC.inverse() * Vec3(spot_R + w * (moved_R - spot_R));
  }
  return X_CS_refined;
}

// One step of the hybrid law from the features to the plate's image s_d, Z_d on the refined spot frame, with the
// axis target n_R; the outcome's convergence by the servo error (and the position, task.position_tolerance_m).
ControllerNode::Outcome ControllerNode::StepHybrid(const Pose& X_RT, const Pose& X_CS, const Pose& X_CS_refined,
                                                   const Vec3& n_R, const hfv::camera::Features& s_d,
                                                   const hfv::camera::Depths& Z_d, const TickInputs& in) {
  hfv::control::HybridInput h;
  for (int i = 0; i < 8; ++i) {
    h.s_px[i] = in.features.s_px()[i];
    h.s_d_px[i] = s_d[i];
  }
  for (int i = 0; i < 4; ++i) {
    h.Z_m[i] = in.features.depth_m()[i];
    h.Z_d_m[i] = Z_d[i];
  }
  for (int i = 0; i < 3; ++i) {
    h.f_S[i] = in.wrench.force_n()[i];
    h.f_S[3 + i] = in.wrench.torque_nm()[i];
  }
  h.X_RT = X_RT;
  h.X_RC = X_RC_tick_;
  // Always the orientation-target solve: the tilt step is controller.orientation_gain times the tilt toward n_R
  // and the image law solves vx, vy, vz, wz. With orientation_gain 0 (the parity profile) the tilt is left out
  // of the image law altogether: the six-axis law at the report's K, through one IK step per tick with q6
  // frozen, is unstable and aims at spot poses that need q6 (configs/parity.pbtxt says why).
  h.use_axis_target = true;
  h.axis_target_R = n_R;
  h.line_of_sight_C = X_CS.translation();  // the camera's own spot centre: the touch plane moves it along this line
  h.line_of_sight_weight = line_of_sight_w_;
  hfv::control::HybridOutput out;
  if (hybrid_.Step(h, &state_, &out) != hfv::control::LawStatus::kOk) {
    return Hold(msg::HOLD_INVALID_INPUT);
  }
  Outcome o;
  o.X_RT_target = out.X_RT_next;
  o.servo_error = out.servo_error_rms_px;
  o.image_error = out.image_error_rms_px;
  o.force_error = out.force_error_n;
  o.contact = out.contact;
  o.saturated = out.saturated;
  o.rotation_error = out.axis_error_rad;
  o.converged = out.contact && out.servo_error_rms_px <= servo_threshold_px_;
  if (position_tolerance_m_ > 0.0) {  // and on position (task.position_tolerance_m)
    const Vec3 d = X_RT.translation() - X_RC_tick_ * X_CS_refined.translation();
    o.position_error = (d - d.dot(n_R) * n_R).norm();
    o.converged = o.converged && o.position_error <= position_tolerance_m_;
  }
  return o;
}

// The plate's roll about the spot's normal for this spot: the spot frame's own unless the shaft or the wrist
// would cover a plate sphere on the last centimetre of the approach; for a retry of a spot whose plate was lost
// with the roll it had, another roll.
void ControllerNode::ChooseRoll(long spot, const Pose& X_CS, const msg::JointState& js) {
  const int nj = scene_.psm.NumJoints();
  Eigen::VectorXd q(nj);
  for (int i = 0; i < nj; ++i) q[i] = js.position()[i];
  const bool indexed = spot >= 0 && spot < static_cast<long>(msg::kMaxSpots);
  const bool retry = indexed && plate_lost_[spot] && std::isfinite(roll_tried_[spot]);
  hfv::control::PlateRollParams params = roll_params_;
  if (retry) params.avoid_rad = roll_tried_[spot];
  const hfv::control::PlateRollChoice c =
      hfv::control::ChoosePlateRoll(camera_, X_RC_tick_, X_CS, pattern_, scene_.psm, q, params);
  have_roll_ = true;
  roll_rad_ = c.ok ? c.roll_rad : 0.0;
  if (indexed) {
    plate_lost_[spot] = false;
    if (c.ok) roll_tried_[spot] = roll_rad_;
  }
  if (retry) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-controller: spot %ld: retried with the plate rolled %.0f deg (not %.0f)\n",
                       spot, roll_rad_ * 180.0 / M_PI, params.avoid_rad * 180.0 / M_PI);
    return;
  }
  if (c.ok && roll_rad_ != 0.0) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn,
                 "hfv-controller: spot %ld: plate rolled %.0f deg about the normal (gap %.1f px; %.1f px unrolled)\n",
                 spot, roll_rad_ * 180.0 / M_PI, c.gap_px, c.gap_at_zero_px);
  }
}

void ControllerNode::Publish(uint64_t n, int64_t stamp, const Outcome& o, const TickInputs& in) {
  msg::CartesianPose target;
  hfv::dds::Stamp(target, n, stamp, "R");
  hfv::frames::ToPositionQuaternion(o.X_RT_target, target.position_m().data(), target.orientation_xyzw().data());
  target.valid(!o.holding);
  target_writer_.Write(target);
  path_priority_ = hfv::service::LeaveThePath(startup_.options.rt_priority);

  msg::ControlStatus s;
  hfv::dds::Stamp(s, n, stamp, "");
  s.mode(o.mode);
  s.target_spot(static_cast<int32_t>(o.spot));
  s.servo_error_px_rms(o.servo_error);
  s.image_error_px_rms(o.image_error);
  s.force_error_n(o.force_error);
  s.force_n(in.have_wrench ? in.wrench.force_n()[2] : 0.0);
  s.position_error_m(o.position_error);
  s.rotation_error_rad(o.rotation_error);
  s.in_contact(o.contact);
  s.saturated(o.saturated);
  s.converged(o.converged);
  s.holding(o.holding);
  s.hold_reason(o.hold_reason);
  for (int k = 0; k < 3; ++k) {
    s.normal_target_R()[k] = refiner_.normal_R()[k];
    s.normal_camera_R()[k] = normal_camera_R_[k];
  }
  s.normal_sigma_rad(normal_sigma_rad_);
  s.normal_samples(static_cast<uint32_t>(refiner_.samples()));
  status_writer_.Write(s);
  Heartbeat(n);
}

void ControllerNode::Heartbeat(uint64_t tick) {
  heartbeat_.Publish(tick, lockstep_ ? 0 : SteadyNowNs(), hold_.holding() ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE,
                     msg::HOLD_NONE, ticks_,
                     features_reader_.BadSamples() + spots_reader_.BadSamples() + wrench_reader_.BadSamples() +
                         js_reader_.BadSamples() + directive_reader_.BadSamples(),
                     features_reader_.counters().deadline_misses.load() +
                         wrench_reader_.counters().deadline_misses.load(),
                     0);
}

std::array<double, msg::kMaxSpots> ControllerNode::MakeNanArray() {
  std::array<double, msg::kMaxSpots> a;
  a.fill(std::numeric_limits<double>::quiet_NaN());
  return a;
}

}  // namespace hfv::controller_service
