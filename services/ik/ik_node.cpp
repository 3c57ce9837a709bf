#include "ik_node.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/ready.hpp"
#include "service/log.hpp"

namespace hfv::ik_service {
namespace {

namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using hfv::service::TickWait;
using SteadyClock = std::chrono::steady_clock;
using namespace std::chrono_literals;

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
      command_writer_(participant_, topics::kServoJp, participant_.Profile(QosClass::kCommand)),
      status_writer_(participant_, topics::kIkStatus, participant_.Profile(QosClass::kStatus)),
      target_reader_(participant_, topics::kServoCp, participant_.Profile(QosClass::kCommand), 256),
      js_reader_(participant_, topics::kMeasuredJs, participant_.Profile(QosClass::kSensor), lockstep_ ? 256 : 4),
      directive_reader_(participant_, topics::kDirective, participant_.Profile(QosClass::kCommand), 256),
      target_in_(target_reader_),
      js_in_(js_reader_),
      directive_in_(directive_reader_),
      writers_(participant_, "hfv-ik") {
  writers_.Watch(target_reader_, "PSM1/servo_cp");
  writers_.Watch(directive_reader_, "hfv/directive");
  q_hold_ = scene_.q_home;
  jaw_ = startup.config.psm().jaw().position_rad();
  q_out_.resize(scene_.psm.NumJoints());
}

int IkNode::Run() {
  const std::vector<hfv::service::ReadyCheck> checks = {
      {"a PSM1/servo_cp writer", [&] { return target_reader_.counters().matched >= 1; }},
      {"a PSM1/measured_js writer", [&] { return js_reader_.counters().matched >= 1; }},
      {"a PSM1/servo_jp reader", [&] { return command_writer_.counters().matched >= 1; }},
      {"a hfv/directive writer", [&] { return directive_reader_.counters().matched >= 1; }},
  };
  if (lockstep_ && !hfv::service::AwaitEndpoints("hfv-ik", heartbeat_, checks, 120s)) {
    return hfv::service::StopRequested() ? 0 : 1;
  }
  if (lockstep_) {
    RunLockstep();
  } else {
    RunRealtime();
  }
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-ik: stopped after %llu ticks (%llu holds, %llu abandoned ticks)\n",
               static_cast<unsigned long long>(ticks_), static_cast<unsigned long long>(holds_),
               static_cast<unsigned long long>(abandoned_));
  return 0;
}

void IkNode::RunLockstep() {
  const auto timeout = std::chrono::milliseconds(
      static_cast<int64_t>(1000.0 * startup_.config.sim().lockstep_wall_timeout_s()));
  while (!hfv::service::StopRequested()) {
    uint64_t n = 0;
    if (!js_in_.PeekTick(100ms, &n)) {
      Heartbeat(last_tick_);
      continue;
    }
    msg::JointState js;
    msg::CartesianPose target;
    msg::Directive directive;
    if (js_in_.WaitFor(n, 0ms, js) != TickWait::kReady) continue;
    const TickWait t = target_in_.WaitFor(n, timeout, target);
    if (t == TickWait::kStopped) return;
    if (t != TickWait::kReady) {
      abandoned_++;
      continue;
    }
    const TickWait d = directive_in_.WaitFor(n, timeout, directive);
    if (d == TickWait::kStopped) return;
    if (d != TickWait::kReady) {
      abandoned_++;
      continue;
    }
    Process(n, static_cast<int64_t>(js.header().stamp_ns()), js, target, &directive, msg::HOLD_NONE);
  }
}

void IkNode::RunRealtime() {
  const int64_t stale_ns = static_cast<int64_t>(3.0 * scene_.tick_s * 1e9);
  while (!hfv::service::StopRequested()) {
    msg::CartesianPose target;
    if (!target_reader_.PopWait(target, 100ms)) {
      Heartbeat(last_tick_);
      continue;
    }
    msg::JointState js;
    hfv::dds::ReceiveInfo js_info;
    uint32_t reason = msg::HOLD_NONE;
    // Fresh by arrival (the reader's reception time), never by the sender's stamp: hosts' clocks differ.
    if (!js_reader_.Latest(js, &js_info) || hfv::dds::ArrivalAgeNs(js_info) > stale_ns) {
      reason = msg::HOLD_STALE_INPUT;
    }
    msg::Directive directive;
    const bool have_directive = directive_reader_.Latest(directive);
    Process(target.header().tick(), SteadyNowNs(), js, target, have_directive ? &directive : nullptr, reason);
  }
}

void IkNode::Process(uint64_t tick, int64_t stamp, const msg::JointState& js, const msg::CartesianPose& target,
             const msg::Directive* directive, uint32_t reason) {
  if (lockstep_) hfv::service::SetLogSimTime(stamp);  // the tick's sim time in lockstep
  ticks_++;
  last_tick_ = tick;
  if (ticks_ == 1 && tick > 0) {  // joined a running loop: re-enter through a hold (docs/METHOD.md §Safety)
    startup_hold_ticks_ = static_cast<uint64_t>(std::ceil(kRejoinHoldS / scene_.tick_s));
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-ik: tick %llu: joined a running loop, holding the measured joints for %llu ticks\n",
                 static_cast<unsigned long long>(tick), static_cast<unsigned long long>(startup_hold_ticks_));
  }
  if (directive != nullptr && std::isfinite(directive->jaw_rad())) jaw_ = directive->jaw_rad();
  const int n = scene_.psm.NumJoints();
  hfv::kinematics::JointVector q_seed(n);
  for (int i = 0; i < n; ++i) q_seed[i] = js.position()[i];
  hfv::ik::IkStatus st;
  const bool foreign_writer = writers_.Holding(tick);
  if (reason == msg::HOLD_NONE && !AllFinite(js.position().data(), n)) reason = msg::HOLD_INVALID_INPUT;
  if (reason == msg::HOLD_NONE && foreign_writer) reason = msg::HOLD_FOREIGN_WRITER;
  if (reason == msg::HOLD_NONE && startup_hold_ticks_ > 0) reason = msg::HOLD_STARTUP;
  if (startup_hold_ticks_ > 0) startup_hold_ticks_--;
  if (reason == msg::HOLD_NONE && !target.valid()) reason = msg::HOLD_DIRECTIVE;
  if (reason == msg::HOLD_NONE &&
      (!AllFinite(target.position_m().data(), 3) || !AllFinite(target.orientation_xyzw().data(), 4))) {
    reason = msg::HOLD_INVALID_INPUT;
  }
  if (reason == msg::HOLD_NONE) {
    const hfv::frames::Pose X_RT = hfv::frames::FromPositionQuaternion(target.position_m().data(),
                                                                       target.orientation_xyzw().data());
    if (scene_.ik.mode == hfv::model::IkMode::kSingleStep) {
      st = hfv::ik::StepOnce(scene_.psm, scene_.ik.options, X_RT, q_seed, scene_.ik.alpha, workspace_, q_out_);
      // The report's one step never converges in a tick by design: its output is the command.
      if (st.reason == hfv::ik::IkReason::kInvalidInput) reason = msg::HOLD_INVALID_INPUT;
    } else {
      st = hfv::ik::Solve(scene_.psm, scene_.ik.options, X_RT, q_seed, workspace_, q_out_);
      if (st.reason == hfv::ik::IkReason::kInvalidInput) {
        reason = msg::HOLD_INVALID_INPUT;
      } else if (st.reason == hfv::ik::IkReason::kUnreachable) {
        reason = msg::HOLD_UNREACHABLE;
      } else if (!st.converged && !st.displacement_capped) {
        reason = msg::HOLD_NOT_CONVERGED;
      }
    }
  }
  const bool hold = reason != msg::HOLD_NONE;
  // holding_ starts true (nothing solved yet), so the first tick latches too: never the home pose of the config.
  if (hold && (!holding_ || ticks_ == 1)) {
    // Latch once, when the hold begins: the measured joints if they are usable, else the last command.
    if (AllFinite(js.position().data(), n)) q_hold_ = q_seed;
    holds_++;
  }
  holding_ = hold;
  if (!hold) q_hold_ = q_out_;
  msg::JointCommand cmd;
  hfv::dds::Stamp(cmd, tick, stamp, "");
  for (int i = 0; i < n; ++i) cmd.position()[i] = hold ? q_hold_[i] : q_out_[i];
  cmd.position()[6] = jaw_;
  cmd.hold(false);  // the held joints are commanded explicitly, so the sim's servo keeps them
  command_writer_.Write(cmd);

  msg::IkStatus s;
  hfv::dds::Stamp(s, tick, stamp, "");
  s.converged(st.converged);
  s.residual_position_m(st.residual_position_m);
  s.residual_rotation_rad(st.residual_rotation_rad);
  s.iterations(static_cast<uint32_t>(st.iterations));
  s.limited(st.limited);
  s.holding(hold);
  s.hold_reason(reason);
  status_writer_.Write(s);
  Heartbeat(tick);
}

void IkNode::Heartbeat(uint64_t tick) {
  heartbeat_.Publish(tick, lockstep_ ? 0 : SteadyNowNs(), holding_ ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE,
                     holding_ ? msg::HOLD_NOT_CONVERGED : msg::HOLD_NONE, ticks_,
                     target_reader_.BadSamples() + js_reader_.BadSamples() + directive_reader_.BadSamples(),
                     target_reader_.counters().deadline_misses.load(), 0);
}

}  // namespace hfv::ik_service
