#include "ecm_node.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include "control/spot_frame.hpp"
#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/log.hpp"

namespace hfv::ecm_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::service::LogLevel;
using hfv::service::Logf;
using SteadyClock = std::chrono::steady_clock;

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(SteadyClock::now().time_since_epoch()).count();
}

template <class A>
bool Finite(const A& a, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(a[i])) return false;
  }
  return true;
}

const hfv::config::System& RequireEnabled(const hfv::service::Startup& startup) {
  const hfv::config::System& s = startup.config;
  if (!s.has_ecm_view() || !s.ecm_view().enabled()) {
    throw std::runtime_error("ecm_view.enabled is not true in " + startup.options.config_path +
                             ": nothing to do (the ECM holds ecm.joint_positions); set ecm_view { enabled: true } to "
                             "let hfv-ecm move the endoscope, or do not start hfv-ecm");
  }
  return s;
}

}  // namespace

EcmNode::EcmNode(const hfv::service::Startup& startup)
    : startup_(startup),
      lockstep_(startup.clock_mode == "lockstep"),
      scene_(RequireEnabled(startup)),
      law_(scene_.ecm, scene_.intrinsics, scene_.ecm_view),
      camera_(scene_.intrinsics),
      participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-ecm")),
      heartbeat_(participant_, "ecm"),
      command_writer_(participant_, topics::kEcmServoJp),
      js_reader_(participant_, topics::kEcmMeasuredJs, lockstep_ ? 256 : 4),
      features_reader_(participant_, topics::kFeatures, 256),
      spots_reader_(participant_, topics::kSpotTargets, 256),
      wrench_reader_(participant_, topics::kMeasuredCf, 256),
      tool_reader_(participant_, topics::kMeasuredCp, lockstep_ ? 256 : 4),
      js_in_(js_reader_, topics::kEcmMeasuredJs),
      features_in_(features_reader_, topics::kFeatures),
      spots_in_(spots_reader_, topics::kSpotTargets),
      wrench_in_(wrench_reader_, topics::kMeasuredCf),
      tool_in_(tool_reader_, topics::kMeasuredCp),
      ecm_chain_(scene_.ecm),
      rejoin_hold_ticks_(static_cast<uint64_t>(std::ceil(kRejoinHoldS / scene_.tick_s))) {}

int EcmNode::Run() {
  return hfv::service::RunComponent(
      *this, lockstep_, hfv::service::TickDriverOptions("hfv-ecm", heartbeat_, startup_, scene_.tick_s, participant_));
}

std::vector<hfv::service::InputPort*> EcmNode::Inputs() {
  return {&js_in_, &features_in_, &spots_in_, &wrench_in_, &tool_in_};
}

// Where the image has lost the tool (a sphere hidden or cut, the tool moving out of view), its landmarks are
// projected from the PSM's measured pose and the told camera pose at the ECM's joints (the hand-eye calibration):
// a few pixels off, but always there, so the view can follow the tool back.
bool EcmNode::ToolFromKinematics(const ecm::Vec4& q) {
  const msg::CartesianPose& cp = tool_in_.sample();
  if (!tool_in_.have() || !tool_in_.fresh() || !cp.valid()) return false;
  const hfv::frames::Pose X_RT = hfv::frames::FromPositionQuaternion(cp.position_m().data(), cp.orientation_xyzw().data());
  if (!hfv::frames::IsValidPose(X_RT) ||
      hfv::kinematics::ForwardKinematics(scene_.ecm, q, ecm_chain_) != hfv::kinematics::KinematicsStatus::kOk) {
    return false;
  }
  const hfv::frames::Pose X_CT = scene_.ToldCameraInR(ecm_chain_.X_BT).inverse() * X_RT;
  const auto corners_T = scene_.landmarks.CornersInTool(scene_.landmarks.told_marker_height_m);
  for (int i = 0; i < 4; ++i) {
    hfv::camera::Vec2 uv;
    const hfv::frames::Vec3 p_C = X_CT * corners_T[static_cast<size_t>(i)];
    const bool ok = p_C.z() > 0.0 && camera_.Project(p_C, &uv) == hfv::camera::ProjectStatus::kOk;
    points_[i] = ecm::ImagePoint{ok ? uv.x() : 0.0, ok ? uv.y() : 0.0, ok};
  }
  return true;
}

void EcmNode::Deactivate(const hfv::service::DriverStats& stats) {
  Logf(LogLevel::kInfo, "hfv-ecm: stopped after %llu ticks (%llu moving, %llu holds, %llu abandoned ticks)\n",
       static_cast<unsigned long long>(ticks_), static_cast<unsigned long long>(moving_ticks_),
       static_cast<unsigned long long>(holds_), static_cast<unsigned long long>(stats.abandoned));
}

int EcmNode::GatherPoints(bool* target_depth_known, double* target_depth_m) {
  const msg::Features& f = features_in_.sample();
  const bool features_ok = features_in_.have() && features_in_.fresh() && f.valid() && Finite(f.s_px(), 8);
  for (int i = 0; i < 4; ++i) {
    points_[i].u_px = features_ok ? f.s_px()[2 * i] + scene_.intrinsics.cx_px : 0.0;
    points_[i].v_px = features_ok ? f.s_px()[2 * i + 1] + scene_.intrinsics.cy_px : 0.0;
    points_[i].valid = features_ok;
  }
  for (int i = 4; i < kMaxPoints; ++i) points_[i] = ecm::ImagePoint{};
  *target_depth_known = false;
  *target_depth_m = 0.0;
  if (!spots_in_.have() || !spots_in_.fresh()) return kMaxPoints;
  const msg::SpotTargets& st = spots_in_.sample();
  for (uint32_t i = 0; i < std::min<uint32_t>(st.count(), msg::kMaxSpots); ++i) {
    const msg::SpotTarget& e = st.spots()[i];
    if (e.spot_id() != msg::TARGET_QUARTET || !e.valid() || !Finite(e.position_C_m(), 3) ||
        !Finite(e.normal_C(), 3) || !Finite(e.x_axis_C(), 3)) {
      continue;
    }
    // The quartet's four spheres from the spot frame estimate (z into the skin, x the corner axis): the box the
    // view keeps is the whole quartet's, so that none of its spheres is cut by the border.
    const hfv::frames::Pose X_CS = hfv::control::SpotFrameOf(
        hfv::frames::Vec3(e.position_C_m()[0], e.position_C_m()[1], e.position_C_m()[2]),
        hfv::frames::Vec3(e.normal_C()[0], e.normal_C()[1], e.normal_C()[2]),
        hfv::frames::Vec3(e.x_axis_C()[0], e.x_axis_C()[1], e.x_axis_C()[2]));
    const hfv::frames::Vec3 p_C = X_CS.translation();
    const hfv::frames::Vec3 x = X_CS.linear().col(0), y = X_CS.linear().col(1);
    if (!(p_C.z() > 0.0) || !x.allFinite()) continue;
    for (int k = 0; k < 4; ++k) {
      const hfv::frames::Vec3& c = scene_.landmarks.corners_P[static_cast<size_t>(k)];
      const hfv::frames::Vec3 q_C = p_C + c.x() * x + c.y() * y;
      hfv::camera::Vec2 uv;
      const bool ok = q_C.z() > 0.0 && camera_.Project(q_C, &uv) == hfv::camera::ProjectStatus::kOk;
      points_[4 + k] = ecm::ImagePoint{ok ? uv.x() : 0.0, ok ? uv.y() : 0.0, ok};
    }
    *target_depth_known = true;
    *target_depth_m = p_C.z();
    break;
  }
  return kMaxPoints;
}

bool EcmNode::InContact() const {
  const msg::FilteredWrench& w = wrench_in_.sample();
  if (!wrench_in_.have() || !wrench_in_.fresh() || !w.healthy()) return true;  // unknown: as if in contact
  return w.in_contact();
}

bool EcmNode::HoldCommand(uint32_t reason, ecm::Vec4* q_cmd) {
  if (!holding_) {
    holding_ = true;
    holds_++;
    q_hold_ = q_last_;
    law_.Reset();
  }
  hold_reason_ = reason;
  *q_cmd = q_hold_;
  return have_q_;
}

void EcmNode::Step(const hfv::service::StepTick& t) {
  const uint64_t tick = t.tick;
  if (lockstep_) hfv::service::SetLogSimTime(t.stamp_ns);
  ticks_++;
  last_tick_ = tick;
  if (ticks_ == 1 && tick > 0) {  // joined a running loop: re-enter through a hold (docs/METHOD.md §Safety)
    rejoin_until_ = tick + rejoin_hold_ticks_;
    Logf(LogLevel::kWarn, "hfv-ecm: tick %llu: joined a running loop, holding the ECM for %llu ticks\n",
         static_cast<unsigned long long>(tick), static_cast<unsigned long long>(rejoin_hold_ticks_));
  }
  const msg::JointState& js = js_in_.sample();
  const ecm::Vec4 q(js.position()[0], js.position()[1], js.position()[2], js.position()[3]);
  const bool q_fresh = js_in_.have() && js_in_.fresh();
  const bool q_ok = q_fresh && q.allFinite();
  if (q_ok) {
    q_last_ = q;
    have_q_ = true;
  }
  ecm::Vec4 q_cmd;
  bool command = true;
  if (!q_ok) {
    command = HoldCommand(q_fresh ? msg::HOLD_INVALID_INPUT : msg::HOLD_STALE_INPUT, &q_cmd);
  } else if (tick < rejoin_until_) {
    command = HoldCommand(msg::HOLD_STARTUP, &q_cmd);
  } else {
    ecm::EcmViewInputs in;
    in.q = q;
    in.points = points_.data();
    in.num_points = GatherPoints(&in.target_depth_known, &in.target_depth_m);
    if (!points_[0].valid) ToolFromKinematics(q);
    const bool target_seen = points_[4].valid || points_[5].valid || points_[6].valid || points_[7].valid;
    in.centre_points = target_seen;  // the tool alone is only kept in view: the target may be beside it
    in.tool_in_contact = InContact();
    in.dt_s = scene_.tick_s;
    const ecm::EcmViewOutcome out = law_.Step(in);
    LogMode(tick, out);
    if (out.mode == ecm::EcmViewMode::kInvalidInput || !out.command_valid) {
      command = HoldCommand(msg::HOLD_INVALID_INPUT, &q_cmd);
    } else {
      holding_ = false;
      hold_reason_ = msg::HOLD_NONE;
      q_cmd = out.q_cmd;
      const bool searched = Search(q, target_seen, in.tool_in_contact, out, &q_cmd);
      if (searched || out.mode == ecm::EcmViewMode::kTrack || out.mode == ecm::EcmViewMode::kRecentre) moving_ticks_++;
    }
  }
  Publish(tick, t.stamp_ns, q_cmd, !command);
  Heartbeat(tick);
}

bool EcmNode::Search(const ecm::Vec4& q, bool target_seen, bool in_contact, const ecm::EcmViewOutcome& out,
                     ecm::Vec4* q_cmd) {
  const double dt = scene_.tick_s;
  ticks_without_target_ = target_seen || in_contact ? 0 : ticks_without_target_ + 1;
  const double lower = scene_.ecm.Joint(ecm::kInsertion).lower;
  const bool want = static_cast<double>(ticks_without_target_) * dt >= kSearchAfterS &&
                    out.mode == ecm::EcmViewMode::kHold && q[ecm::kInsertion] > lower;
  if (want != searching_) {
    Logf(LogLevel::kInfo, "hfv-ecm: %s (insertion %.4f m)\n",
         want ? "no target quartet in view: widening the view" : "search ends", q[ecm::kInsertion]);
    searching_ = want;
  }
  if (!want) {
    search_speed_ = 0.0;
    return false;
  }
  const double cap = kSearchSpeedFraction * scene_.ecm_view.velocity_max[ecm::kInsertion];
  search_speed_ = std::min(cap, search_speed_ + scene_.ecm_view.acceleration_max[ecm::kInsertion] * dt);
  (*q_cmd)[ecm::kInsertion] = std::max(lower, q[ecm::kInsertion] - search_speed_ * dt);
  return true;
}

void EcmNode::Publish(uint64_t tick, int64_t stamp, const ecm::Vec4& q_cmd, bool hold_flag) {
  msg::JointCommand cmd;
  hfv::dds::Stamp(cmd, tick, stamp, "");
  for (int i = 0; i < 7; ++i) cmd.position()[i] = i < ecm::kEcmJoints && !hold_flag ? q_cmd[i] : 0.0;
  cmd.hold(hold_flag);  // true only with no joints ever measured: no target, the sim's watchdog holds the ECM
  command_writer_.Write(cmd);
}

void EcmNode::LogMode(uint64_t tick, const ecm::EcmViewOutcome& out) {
  if (logged_mode_ && out.mode == last_mode_) return;
  Logf(LogLevel::kInfo,
       "hfv-ecm: tick %llu: %s%s%s (%d valid points, image error (%.1f, %.1f) px, depth %s, error %.4f m)\n",
       static_cast<unsigned long long>(tick), logged_mode_ ? ecm::ToString(last_mode_) : "",
       logged_mode_ ? " -> " : "", ecm::ToString(out.mode), out.num_valid_points, out.image_error_px.x(),
       out.image_error_px.y(), out.depth_used ? "used" : "unknown", out.depth_error_m);
  last_mode_ = out.mode;
  logged_mode_ = true;
}

void EcmNode::Heartbeat(uint64_t tick) {
  heartbeat_.Publish(tick, lockstep_ ? 0 : SteadyNowNs(), holding_ ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE,
                     hold_reason_, ticks_,
                     js_reader_.BadSamples() + features_reader_.BadSamples() + spots_reader_.BadSamples() +
                         wrench_reader_.BadSamples(),
                     js_reader_.counters().deadline_misses.load(), 0);
}

}  // namespace hfv::ecm_service
