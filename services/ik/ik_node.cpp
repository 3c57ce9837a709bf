#include "ik_node.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/log.hpp"

namespace hfv::ik_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using SteadyClock = std::chrono::steady_clock;

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(SteadyClock::now().time_since_epoch()).count();
}

bool AllFinite(const double* v, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

}  // namespace

IkNode::IkNode(const hfv::service::Startup& startup)
    : startup_(startup),
      lockstep_(startup.clock_mode == "lockstep"),
      scene_(startup.config),
      workspace_(scene_.psm),
      participant_(hfv::service::ParticipantOptionsFor(startup, "hfv-ik")),
      heartbeat_(participant_, "ik"),
      command_writer_(participant_, topics::kServoJp),
      status_writer_(participant_, topics::kIkStatus),
      target_reader_(participant_, topics::kServoCp, 256),
      js_reader_(participant_, topics::TickJointState(lockstep_), lockstep_ ? 256 : 4),
      directive_reader_(participant_, topics::kDirective, 256),
      js_in_(js_reader_, topics::TickJointState(lockstep_).name),
      target_in_(target_reader_, topics::kServoCp),
      directive_in_(directive_reader_, topics::kDirective),
      writers_(participant_, "hfv-ik"),
      hold_(scene_.q_home, static_cast<uint64_t>(std::ceil(kRejoinHoldS / scene_.tick_s))) {
  writers_.Watch(target_reader_, "PSM1/servo_cp");
  writers_.Watch(directive_reader_, "hfv/directive");
  jaw_ = startup.config.psm().jaw().position_rad();
  q_seed_.resize(scene_.psm.NumJoints());
  q_out_.resize(scene_.psm.NumJoints());
}

int IkNode::Run() {
  return hfv::service::RunComponent(
      *this, lockstep_, hfv::service::TickDriverOptions("hfv-ik", heartbeat_, startup_, scene_.tick_s, participant_));
}

std::vector<hfv::service::InputPort*> IkNode::Inputs() {
  if (lockstep_) return {&js_in_, &target_in_, &directive_in_};
  return {&target_in_, &js_in_, &directive_in_};
}

void IkNode::Deactivate(const hfv::service::DriverStats& stats) {
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-ik: stopped after %llu ticks (%llu holds, %llu abandoned ticks)\n",
               static_cast<unsigned long long>(ticks_), static_cast<unsigned long long>(hold_.holds()),
               static_cast<unsigned long long>(stats.abandoned));
}

void IkNode::Step(const hfv::service::StepTick& t) {
  const uint64_t tick = t.tick;
  const int64_t stamp = t.stamp_ns;
  const msg::JointState& js = js_in_.sample();
  const msg::CartesianPose& target = target_in_.sample();
  if (lockstep_) hfv::service::SetLogSimTime(stamp);  // the tick's sim time in lockstep
  ticks_++;
  last_tick_ = tick;
  // Fresh by arrival (the reader's reception time), never by the sender's stamp: hosts' clocks differ.
  const bool js_ok = js_in_.have() && js_in_.fresh();
  if (directive_in_.have() && std::isfinite(directive_in_.sample().jaw_rad())) jaw_ = directive_in_.sample().jaw_rad();
  const int n = scene_.psm.NumJoints();
  for (int i = 0; i < n; ++i) q_seed_[i] = js.position()[i];
  hfv::ik::IkHoldInput in;
  in.tick = tick;
  in.first_tick = ticks_ == 1;
  in.stale_reason = js_ok ? msg::HOLD_NONE : msg::HOLD_STALE_INPUT;
  in.foreign_writer = writers_.Holding(tick);
  in.target_valid = target.valid();
  in.target_finite = AllFinite(target.position_m().data(), 3) && AllFinite(target.orientation_xyzw().data(), 4);
  in.q_measured = &q_seed_;
  in.q_solved = &q_out_;
  const bool single_step = scene_.ik.mode == hfv::model::IkMode::kSingleStep;
  const hfv::ik::IkHoldOutcome h = hold_.Step(in, single_step, [&] {
    const hfv::frames::Pose X_RT = hfv::frames::FromPositionQuaternion(target.position_m().data(),
                                                                       target.orientation_xyzw().data());
    if (single_step) {
      return hfv::ik::StepOnce(scene_.psm, scene_.ik.options, X_RT, q_seed_, scene_.ik.alpha, workspace_, q_out_);
    }
    return hfv::ik::Solve(scene_.psm, scene_.ik.options, X_RT, q_seed_, workspace_, q_out_);
  });
  if (h.rejoined) {  // joined a running loop: re-enter through a hold (docs/METHOD.md §Safety)
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-ik: tick %llu: joined a running loop, holding the measured joints for %llu ticks\n",
                 static_cast<unsigned long long>(tick), static_cast<unsigned long long>(hold_.rejoin_hold_ticks()));
  }
  const hfv::ik::IkStatus& st = h.status;
  msg::JointCommand cmd;
  hfv::dds::Stamp(cmd, tick, stamp, "");
  for (int i = 0; i < n; ++i) cmd.position()[i] = (*h.command)[i];
  cmd.position()[6] = jaw_;
  cmd.hold(false);  // the held joints are commanded explicitly, so the sim's servo keeps them
  command_writer_.Write(cmd);
  // The status and the heartbeat below the loop's priority: the command is out (service::LeaveThePath).
  const int path_priority = hfv::service::LeaveThePath(startup_.options.rt_priority);

  msg::IkStatus s;
  hfv::dds::Stamp(s, tick, stamp, "");
  s.converged(st.converged);
  s.residual_position_m(st.residual_position_m);
  s.residual_rotation_rad(st.residual_rotation_rad);
  s.iterations(static_cast<uint32_t>(st.iterations));
  s.limited(st.limited);
  s.holding(h.hold);
  s.hold_reason(h.reason);
  status_writer_.Write(s);
  Heartbeat(tick);
  hfv::service::BackOnThePath(path_priority);
}

void IkNode::Heartbeat(uint64_t tick) {
  const bool holding = hold_.holding();
  heartbeat_.Publish(tick, lockstep_ ? 0 : SteadyNowNs(), holding ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE,
                     holding ? msg::HOLD_NOT_CONVERGED : msg::HOLD_NONE, ticks_,
                     target_reader_.BadSamples() + js_reader_.BadSamples() + directive_reader_.BadSamples(),
                     target_reader_.counters().deadline_misses.load(), 0);
}

}  // namespace hfv::ik_service
