#include "sim/sim_node.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <thread>

#include "config/config.hpp"
#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "service/log.hpp"
#include "service/start_gate.hpp"

namespace hfv::sim {
namespace {

using Clock = std::chrono::steady_clock;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}

config::ConfigError ConfigFieldError(const service::Startup& startup, const std::string& field,
                                     const std::string& message) {
  config::Issue issue;
  issue.field_path = field;
  issue.message = message;
  return config::ConfigError(startup.options.config_path, {issue});
}

WorldParameters MakeWorldParameters(const service::Startup& startup, const model::Scene& scene) {
  const config::System& s = startup.config;
  WorldParameters p = DefaultPsmWorldParameters(scene.psm, scene.X_WR);
  p.step_s = s.sim().physics_step_s();
  p.steps_per_tick = static_cast<int>(s.sim().steps_per_tick());
  p.watchdog_s = s.sim().watchdog_s();
  p.limit_policy = s.sim().invalid_command_policy() == config::CLAMP ? LimitPolicy::kClamp : LimitPolicy::kReject;
  p.force_guard_n = s.sim().force_guard_n();
  p.force_guard_horizon_s = s.sim().force_guard_horizon_s();
  p.command_step_cap_factor = 1.0 + s.sim().command_step_margin();
  for (int i = 0; i < s.psm().joints_size() && i < static_cast<int>(p.servos.size()); ++i) {
    p.servos[i].effort_limit = s.psm().joints(i).effort_limit();
  }
  if (s.skin().contact_model() != config::EXPLICIT_SPRING) {
    throw ConfigFieldError(startup, "skin.contact_model",
                           "only EXPLICIT_SPRING is implemented by hfv-sim (Bullet's own contact is linear only "
                           "below 0.8 of the tip radius, docs/METHOD.md §Facts)");
  }
  p.skin.stiffness_n_per_m = s.skin().stiffness_n_per_m();
  p.skin.damping_n_s_per_m = s.skin().damping_n_s_per_m();
  p.skin.friction_coefficient = s.skin().friction_coefficient();
  p.skin.center_x_m = s.skin().centre().x_m();
  p.skin.center_y_m = s.skin().centre().y_m();
  p.skin.size_x_m = s.skin().size_x_m();
  p.skin.size_y_m = s.skin().size_y_m();
  p.skin.thickness_m = s.skin().thickness_m();
  p.skin.surface = scene.truth.surface;
  p.q_initial = scene.q_home;
  const auto& jaw = s.psm().jaw();
  p.jaw.lower_rad = jaw.lower_rad();
  p.jaw.upper_rad = jaw.upper_rad();
  p.jaw.q_initial_rad = jaw.position_rad();
  p.jaw.velocity_limit_rad_per_s = jaw.velocity_limit_rad_per_s();
  return p;
}

EcmServoParameters MakeEcmServoParameters(const service::Startup& startup, const model::Scene& scene) {
  const config::System& s = startup.config;
  EcmServoParameters p;
  p.step_s = s.sim().physics_step_s();
  p.steps_per_tick = static_cast<int>(s.sim().steps_per_tick());
  p.watchdog_s = s.sim().watchdog_s();
  p.limit_policy = s.sim().invalid_command_policy() == config::CLAMP ? LimitPolicy::kClamp : LimitPolicy::kReject;
  p.command_step_cap_factor = 1.0 + s.sim().command_step_margin();
  p.q_initial = scene.q_ecm;
  p.X_WE = scene.X_WE;
  return p;
}

void CopyPose(const frames::Pose& X, std::array<double, 3>& p, std::array<double, 4>& q) {
  frames::ToPositionQuaternion(X, p.data(), q.data());
}

void SetSample(msg::WrenchSample& out, const Wrench& w) {
  for (int i = 0; i < 3; ++i) {
    out.force_n()[i] = w[i];
    out.torque_nm()[i] = w[3 + i];
  }
}

}  // namespace

SimNode::SimNode(const service::Startup& startup, const SimRunOptions& options)
    : startup_(startup),
      options_(options),
      lockstep_(startup.clock_mode == "lockstep"),
      scene_(startup.config),
      world_(scene_.psm, MakeWorldParameters(startup, scene_)),
      ecm_(scene_.ecm, MakeEcmServoParameters(startup, scene_), scene_.X_WC),
      view_(MakeSceneViewParameters(startup.config, scene_)),
      participant_(service::ParticipantOptionsFor(startup, "hfv-sim")),
      heartbeat_(participant_, "sim"),
      clock_writer_(participant_, topics::kClock),
      js_writer_(participant_, topics::kMeasuredJs),
      js_tick_writer_(lockstep_ ? nullptr
                                : std::make_unique<dds::Writer<msg::JointStatePubSubType>>(participant_,
                                                                                           topics::kJointStateTick)),
      cp_writer_(participant_, topics::kMeasuredCp),
      wrench_writer_(participant_, topics::kRawWrench),
      image_writer_(participant_, topics::kImage),
      truth_writer_(participant_, topics::kGroundTruth),
      status_writer_(participant_, topics::kSimStatus),
      ecm_js_writer_(participant_, topics::kEcmMeasuredJs),
      ecm_cp_writer_(participant_, topics::kEcmMeasuredCp),
      command_reader_(participant_, topics::kServoJp, 256),
      colours_reader_(participant_, topics::kLandmarkColours, 64),
      operator_reader_(participant_, topics::kOperator, 16),
      ecm_reader_(participant_, topics::kEcmServoJp, 256),
      heartbeat_reader_(std::make_unique<dds::Reader<msg::HeartbeatPubSubType>>(
          participant_, topics::kHeartbeat, 1024)),
      frames_(startup.config, scene_, view_, image_writer_) {
  const auto& cam = startup.config.camera();
  if (cam.width_px() > msg::kImageMaxWidth || cam.height_px() > msg::kImageMaxHeight) {
    throw ConfigFieldError(startup, "camera.width_px", "the image type holds at most " +
                                                  std::to_string(msg::kImageMaxWidth) + " x " +
                                                  std::to_string(msg::kImageMaxHeight) + " px");
  }
  if (scene_.truth.X_WS.size() > msg::kMaxSpots) {
    throw ConfigFieldError(startup, "spots", "at most " + std::to_string(msg::kMaxSpots) + " spots fit the wire types");
  }
  steps_per_tick_ = world_.Parameters().steps_per_tick;
  step_s_ = world_.Parameters().step_s;
  tick_s_ = step_s_ * steps_per_tick_;
  spot_status_.fill(msg::SPOT_PENDING);
  ecm_reader_.AcceptOneWriter();
}

int SimNode::Run() {
  frames_.WarmUp(MakeImageJob(world_, ecm_.X_WC(), 0, 0, /*from_tick_record=*/false, spot_status_));
  if (lockstep_) {
    if (!AwaitStart()) return service::StopRequested() ? 0 : 1;
    // The heartbeats are read only by the start gate: without the reader, no service sends its per-tick
    // heartbeat to the sim any more (7 samples a tick that woke the sim's receive thread; docs/PERFORMANCE.md).
    heartbeat_reader_.reset();
    RunLockstep();
  } else {
    heartbeat_reader_.reset();
    RunRealtime();
    PrintRealtimeRates();
  }
  // Over UDP the last ticks' samples may still be unacknowledged: let them arrive before the writers go.
  if (!participant_.Flush(std::chrono::milliseconds(1000))) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-sim: some readers did not acknowledge the last samples within 1 s\n");
  }
  hfv::service::Logf(hfv::service::LogLevel::kInfo,
               "hfv-sim: stopped after %llu ticks (%.3f s of sim time), %llu loaned image writes, %llu ticks "
               "without the previous tick's landmark colours, %llu of %llu commands force-limited\n",
               static_cast<unsigned long long>(tick_), world_.Time_s(),
               static_cast<unsigned long long>(image_writer_.LoanedWrites()),
               static_cast<unsigned long long>(colours_late_),
               static_cast<unsigned long long>(world_.ForceGuardState().limited_n),
               static_cast<unsigned long long>(world_.ForceGuardState().checked_n));
  const CommandGuardStatus& e = ecm_.GuardStatus();
  hfv::service::Logf(hfv::service::LogLevel::kInfo,
                     "hfv-sim: ECM commands: accepted %llu, clamped %llu, rejected non-finite %llu, out of limits "
                     "%llu, step %llu, wrong size %llu, stale %llu, foreign %llu; lockstep timeouts %llu, holds %llu\n",
                     static_cast<unsigned long long>(e.accepted_n), static_cast<unsigned long long>(e.clamped_n),
                     static_cast<unsigned long long>(e.rejected_non_finite_n),
                     static_cast<unsigned long long>(e.rejected_out_of_limits_n),
                     static_cast<unsigned long long>(e.rejected_step_n),
                     static_cast<unsigned long long>(e.rejected_wrong_size_n),
                     static_cast<unsigned long long>(ecm_commands_stale_),
                     static_cast<unsigned long long>(ecm_reader_.ForeignSamples()),
                     static_cast<unsigned long long>(ecm_timeouts_), static_cast<unsigned long long>(e.holds_n));
  return 0;
}

int64_t SimNode::StampNs() const {
  return lockstep_ ? static_cast<int64_t>(std::llround(world_.Time_s() * 1e9)) : SteadyNowNs();
}

bool SimNode::AwaitStart() {
  service::StartGate gate(options_.await_services);
  service::StartGateWait wait;
  wait.process = "hfv-sim";
  wait.timeout_s = options_.await_timeout_s;
  wait.stamp_ns = StampNs();
  // Endpoints of the awaited services that the sim itself must have matched before tick 0.
  wait.endpoints_missing = [&] {
    std::string missing;
    if (gate.Awaits("ik") && command_reader_.counters().matched.load() < 1) missing += " (ik's joint command writer)";
    if (gate.Awaits("camera") && image_writer_.counters().matched.load() < 1) missing += " (camera's image reader)";
    if (gate.Awaits("force") && wrench_writer_.counters().matched.load() < 1) missing += " (force's wrench reader)";
    if (gate.Awaits("supervisor") && colours_reader_.counters().matched.load() < 1) {
      missing += " (supervisor's landmark colours writer)";
    }
    return missing;
  };
  return service::AwaitStartGate(gate, *heartbeat_reader_, heartbeat_, wait);
}

void SimNode::RunLockstep() {
  const auto wall_timeout = std::chrono::duration<double>(startup_.config.sim().lockstep_wall_timeout_s());
  const auto tick_period = std::chrono::duration<double>(tick_s_);
  wall_start_ = Clock::now();
  for (;;) {
    if (service::StopRequested()) return;
    // The tick's wall budget, for the colours of tick n-1 and command(n) together: the full wall timeout
    // normally, one tick period while already timed out.
    const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                          timed_out_ ? tick_period : wall_timeout);
    AwaitColours(until);
    PublishTick(options_.publish_images);
    if (options_.max_ticks >= 0 && static_cast<int64_t>(tick_) >= options_.max_ticks) return;
    msg::JointCommand cmd;
    bool got = false;
    while (!got && !service::StopRequested()) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now());
      if (left.count() <= 0) break;
      dds::ReceiveInfo info;
      if (!command_reader_.PopWait(cmd, std::min(left, std::chrono::milliseconds(100)), &info)) continue;
      if (!FromCommander(info, cmd.header().tick() == tick_)) continue;
      if (cmd.header().tick() == tick_) {
        got = true;
      } else {
        commands_stale_++;
      }
    }
    if (service::StopRequested()) return;
    TakeOperatorRequests();
    if (got) {
      timed_out_ = false;
      ApplyCommand(cmd);
    } else {
      if (!timed_out_) {
        hfv::service::Logf(hfv::service::LogLevel::kWarn,
                     "hfv-sim: tick %llu: no joint command within %.1f s of wall time: advancing without "
                     "commands (the watchdog holds the arm)\n",
                     static_cast<unsigned long long>(tick_), wall_timeout.count());
      }
      timed_out_ = true;
      lockstep_timeouts_++;
      requested_hold_ = false;
      world_.TickWithoutCommand();
    }
    TickEcm(until);
    ++tick_;
  }
}

void SimNode::TickEcm(Clock::time_point until) {
  msg::JointCommand cmd;
  bool got = false;
  for (;;) {
    const int matched = ecm_reader_.counters().matched.load();
    if (matched > ecm_matched_seen_ && tick_ > 0 && !ecm_timed_out_) {
      // A commander joining the running loop has its first ticks to catch up on: one of its inputs of this tick may
      // have been written before its reader matched, and it would wait for that input while the sim waits for it.
      hfv::service::Logf(hfv::service::LogLevel::kWarn,
                         "hfv-sim: tick %llu: an ECM/servo_jp writer matched during the run: its commands are taken as "
                         "they come until one of its tick arrives\n",
                         static_cast<unsigned long long>(tick_));
      ecm_timed_out_ = true;
    }
    ecm_matched_seen_ = matched;
    const bool waiting = !ecm_timed_out_ && matched >= 1 && !service::StopRequested();
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now());
    const bool popped = waiting && left.count() > 0
                            ? ecm_reader_.PopWait(cmd, std::min(left, std::chrono::milliseconds(100)))
                            : ecm_reader_.Pop(cmd);
    if (popped) {
      if (cmd.header().tick() == tick_) {
        got = true;
        break;
      }
      ecm_commands_stale_++;
      continue;
    }
    if (!waiting) break;
    if (left.count() <= 0) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn,
                         "hfv-sim: tick %llu: no ECM/servo_jp within the wall timeout although a writer is matched: "
                         "ECM commands are taken as they come until the next one of its tick\n",
                         static_cast<unsigned long long>(tick_));
      ecm_timed_out_ = true;
      ecm_timeouts_++;
      break;
    }
  }
  if (got) ecm_timed_out_ = false;
  CheckEcmCommander();
  if (got && !ecm_foreign_hold_) ApplyEcmCommand(cmd);
  ecm_.Advance(steps_per_tick_);
}

void SimNode::ApplyEcmCommand(const msg::JointCommand& cmd) {
  if (cmd.hold()) return;  // no new target; the ECM's watchdog holds it once its time has passed
  const int n = ecm_.Model().NumJoints();
  kinematics::JointVector q(n);
  for (int i = 0; i < n; ++i) q[i] = cmd.position()[i];
  const CommandVerdict v = ecm_.SetTarget(q, steps_per_tick_);
  if (!IsUsable(v)) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-sim: tick %llu: ECM/servo_jp refused: %s\n",
                       static_cast<unsigned long long>(tick_), guard::ToString(v));
  }
}

void SimNode::CheckEcmCommander() {
  const uint64_t n = ecm_reader_.ForeignSamples();
  if (n == ecm_foreign_seen_) return;
  ecm_foreign_seen_ = n;
  if (ecm_foreign_hold_) return;
  ecm_foreign_hold_ = true;
  ecm_id_at_hold_ = operator_last_id_;
  ecm_.HoldNow();
  const std::array<uint8_t, 16> guid = ecm_reader_.ForeignWriter();
  hfv::service::Logf(hfv::service::LogLevel::kError,
                     "hfv-sim: tick %llu: refused ECM/servo_jp from a second writer (%s): the ECM holds until the "
                     "operator clears it (hfv-monitor pub clear-commander)\n",
                     static_cast<unsigned long long>(tick_), dds::WriterName(guid).c_str());
}

void SimNode::PublishEcm(int64_t stamp) {
  dds::Stamp(ecm_js_, tick_, stamp, "");
  const int n = ecm_.Model().NumJoints();
  for (int i = 0; i < 7; ++i) {
    ecm_js_.position()[i] = i < n ? ecm_.Position()[i] : 0.0;
    ecm_js_.velocity()[i] = i < n ? ecm_.Velocity()[i] : 0.0;
    ecm_js_.effort()[i] = 0.0;
  }
  ecm_js_writer_.Write(ecm_js_);
  dds::Stamp(ecm_cp_, tick_, stamp, "E");
  CopyPose(ecm_.X_EC(), ecm_cp_.position_m(), ecm_cp_.orientation_xyzw());
  ecm_cp_.valid(true);
  ecm_cp_writer_.Write(ecm_cp_);
}

void SimNode::ApplyCommand(const msg::JointCommand& cmd) {
  requested_hold_ = cmd.hold();
  if (foreign_hold_) {  // held for a refused commander: nobody's command moves the arm until it is cleared
    world_.TickWithoutCommand();
  } else if (cmd.hold()) {
    world_.TickWithoutCommand();
  } else {
    kinematics::JointVector q(6);
    for (int i = 0; i < 6; ++i) q[i] = cmd.position()[i];
    world_.SetJawTarget(cmd.position()[6]);  // moved by the tick, with the arm
    world_.Tick(q);
  }
}

bool SimNode::FromCommander(const dds::ReceiveInfo& info, bool usable) {
  if (commander_latched_ && info.writer != commander_ && !foreign_hold_) {
    const CommandGuardStatus& g = world_.GuardStatus();
    const bool silent = g.holding && !requested_hold_ && world_.Time_s() - g.last_command_s >= world_.Parameters().watchdog_s;
    if (!command_reader_.WriterMatched(commander_) || silent) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn,
                         "hfv-sim: tick %llu: the commander (%s) %s: its latch is released\n",
                         static_cast<unsigned long long>(tick_), commander_name_.c_str(),
                         silent ? "has been silent for the watchdog's time (the arm holds)" : "left");
      commander_latched_ = false;
    }
  }
  if (!commander_latched_ && !foreign_hold_) {
    if (!usable) return true;  // judged (as stale) by the caller; not latched on it
    commander_latched_ = true;
    commander_ = info.writer;
    // Named now: the pid its participant announced is forgotten as soon as the participant leaves.
    commander_name_ = dds::WriterName(info.writer_guid);
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-sim: tick %llu: commander latched: %s\n",
                       static_cast<unsigned long long>(tick_), commander_name_.c_str());
    return true;
  }
  if (commander_latched_ && info.writer == commander_) return true;
  commands_foreign_++;
  const std::string name = dds::WriterName(info.writer_guid);
  std::snprintf(status_.foreign_commander().data(), status_.foreign_commander().size(), "%s", name.c_str());
  if (!foreign_hold_) {
    foreign_hold_ = true;
    operator_id_at_hold_ = operator_last_id_;
    world_.HoldNow();
    hfv::service::Logf(hfv::service::LogLevel::kError,
                       "hfv-sim: tick %llu: refused PSM1/servo_jp from a second writer (%s; the commander is %s): the "
                       "arm holds until the operator clears it (hfv-monitor pub clear-commander)\n",
                       static_cast<unsigned long long>(tick_), name.c_str(), commander_name_.c_str());
  }
  return false;
}

void SimNode::TakeOperatorRequests() {
  msg::OperatorCommand c;
  while (operator_reader_.Pop(c)) {
    operator_last_id_ = std::max(operator_last_id_, c.request_id());
    if (c.action() != msg::OPERATOR_CLEAR_COMMANDER) continue;
    const auto& o = c.origin();
    const std::string origin(o.data(), strnlen(o.data(), o.size()));
    const bool ecm_cleared = ecm_foreign_hold_ && c.request_id() > ecm_id_at_hold_;
    if (ecm_cleared) {
      ecm_foreign_hold_ = false;
      ecm_reader_.ReleaseWriter();
      ecm_foreign_seen_ = ecm_reader_.ForeignSamples();
      hfv::service::Logf(hfv::service::LogLevel::kWarn,
                         "hfv-sim: tick %llu: clear-commander request %llu from %s: the ECM's hold ends with the next "
                         "ECM command, whose writer is latched\n",
                         static_cast<unsigned long long>(tick_), static_cast<unsigned long long>(c.request_id()),
                         origin.c_str());
    }
    if (!foreign_hold_ || c.request_id() <= operator_id_at_hold_) {
      if (ecm_cleared) continue;
      hfv::service::Logf(hfv::service::LogLevel::kInfo,
                         "hfv-sim: tick %llu: clear-commander request %llu from %s: nothing to clear\n",
                         static_cast<unsigned long long>(tick_), static_cast<unsigned long long>(c.request_id()),
                         origin.c_str());
      continue;
    }
    foreign_hold_ = false;
    commander_latched_ = false;
    hfv::service::Logf(hfv::service::LogLevel::kWarn,
                       "hfv-sim: tick %llu: clear-commander request %llu from %s: the hold for %s ends with the next "
                       "command, whose writer is latched\n",
                       static_cast<unsigned long long>(tick_), static_cast<unsigned long long>(c.request_id()),
                       origin.c_str(), status_.foreign_commander().data());
  }
}

void SimNode::ApplyColours(const msg::LandmarkColours& c) {
  const int n = static_cast<int>(std::min<uint32_t>(c.spot_count(), msg::kMaxSpots));
  for (int i = 0; i < n; ++i) spot_status_[i] = c.spots()[i];
  colours_tick_ = static_cast<int64_t>(c.header().tick());
}

void SimNode::UpdateColours() {
  msg::LandmarkColours c;
  while (colours_reader_.Pop(c)) ApplyColours(c);
}

void SimNode::AwaitColours(Clock::time_point until) {
  msg::LandmarkColours c;
  const int64_t want = static_cast<int64_t>(tick_) - 1;
  if (want >= 0 && colours_tick_ < want && !timed_out_ && colours_reader_.counters().matched.load() >= 1) {
    const auto timeout = std::max(std::chrono::milliseconds(0),
                                  std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now()));
    if (colours_reader_.PopUntil(c, [&](const msg::LandmarkColours& m) {
          return static_cast<int64_t>(m.header().tick()) >= want;
        }, timeout)) {
      ApplyColours(c);
    } else {
      colours_late_++;
    }
  }
  while (colours_reader_.Pop(c)) ApplyColours(c);
}

void SimNode::RunRealtime() {
  const auto step = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(step_s_));
  const auto frame = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / startup_.config.camera().rate_hz()));
  const auto slip_after = std::chrono::milliseconds(50);
  wall_start_ = Clock::now();
  auto next_step = wall_start_;
  auto next_frame = wall_start_;
  int step_in_tick = 0;
  // Frames are rendered and sent on their own thread, so that the 1 kHz physics loop never waits for one
  // (a frame takes about 0.6 ms to render and 0.8 ms to send). docs/PERFORMANCE.md.
  frames_.StartThread();
  struct JoinRender {
    FramePipeline& frames;
    ~JoinRender() { frames.StopThread(); }
  } join_render{frames_};
  PublishTick(options_.publish_images);
  next_frame += frame;
  while (!service::StopRequested()) {
    std::this_thread::sleep_until(next_step);
    const auto now = Clock::now();
    if (now - next_step > slip_after) {  // stalled: restart the schedule from now, do not burst
      realtime_slips_++;
      next_step = now;
      next_frame = now;
    }
    next_step += step;
    msg::JointCommand cmd, next;
    bool have = false;
    dds::ReceiveInfo info;
    while (command_reader_.Pop(next, &info)) {  // the newest command of the commander wins
      if (!FromCommander(info, true)) continue;
      cmd = next;
      have = true;
    }
    if (++operator_poll_ >= steps_per_tick_) {
      operator_poll_ = 0;
      TakeOperatorRequests();
    }
    if (foreign_hold_) have = false;
    if (have) {
      rt_commands_++;
      const int64_t image_stamp = frames_.StampOf(cmd.header().tick());
      if (image_stamp >= 0) {
        image_to_command_.Add(SteadyNowNs() - image_stamp, cmd.header().tick());
      } else {
        rt_commands_without_image_++;
      }
      requested_hold_ = cmd.hold();
      if (!cmd.hold()) {
        kinematics::JointVector q(6);
        for (int i = 0; i < 6; ++i) q[i] = cmd.position()[i];
        world_.SetJointTarget(q, steps_per_tick_);
        world_.SetJawTarget(cmd.position()[6]);
      }
    }
    {
      msg::JointCommand ecm_cmd, ecm_next;
      bool ecm_have = false;
      while (ecm_reader_.Pop(ecm_next)) {  // the newest wins
        ecm_cmd = ecm_next;
        ecm_have = true;
      }
      CheckEcmCommander();
      if (ecm_have && !ecm_foreign_hold_) ApplyEcmCommand(ecm_cmd);
    }
    world_.Step();  // the arm and the jaw
    ecm_.Step();
    rt_steps_++;
    const StepRecord& s = world_.LastStep();
    if (rt_samples_ < static_cast<int>(msg::kMaxWrenchSamples)) {
      rt_wrench_[rt_samples_] = s.wrench_S;
      rt_normal_[rt_samples_] = s.contact.normal_force_n;
      ++rt_samples_;
    }
    PublishJointState(s.joints);
    if (++step_in_tick >= steps_per_tick_) {
      step_in_tick = 0;
      ++tick_;
      UpdateColours();
      const bool image_due = options_.publish_images && Clock::now() >= next_frame;
      if (image_due) next_frame += frame;
      PublishTick(image_due);
      if (options_.max_ticks >= 0 && static_cast<int64_t>(tick_) >= options_.max_ticks) return;
    }
  }
}

void SimNode::PrintRealtimeRates() const {
  const double wall = std::chrono::duration<double>(Clock::now() - wall_start_).count();
  auto hz = [&](uint64_t n) { return wall > 0.0 ? static_cast<double>(n) / wall : 0.0; };
  hfv::service::Logf(hfv::service::LogLevel::kInfo,
               "hfv-sim: realtime rates over %.3f s: physics %.2f Hz (%llu steps), images %.3f Hz, commands "
               "applied %.3f Hz (%llu without a known image), slips %llu, frames replaced before rendering %llu\n",
               wall, hz(rt_steps_), static_cast<unsigned long long>(rt_steps_), hz(frames_.Images()), hz(rt_commands_),
               static_cast<unsigned long long>(rt_commands_without_image_),
               static_cast<unsigned long long>(realtime_slips_), static_cast<unsigned long long>(frames_.FramesReplaced()));
  hfv::service::Logf(hfv::service::LogLevel::kInfo,
               "hfv-sim: realtime image->command latency: n %llu p50_us %.0f p99_us %.0f max_us %.0f (image tick %llu "
               "of %llu images), max_after_first_us %.0f, over 10 ms: %llu (image ticks %s); p90_us %.0f p95_us %.0f\n",
               static_cast<unsigned long long>(image_to_command_.Count()), image_to_command_.QuantileUs(0.5),
               image_to_command_.QuantileUs(0.99), image_to_command_.MaxUs(),
               static_cast<unsigned long long>(image_to_command_.MaxAt()),
               static_cast<unsigned long long>(frames_.Images()), image_to_command_.MaxAfterFirstUs(),
               static_cast<unsigned long long>(image_to_command_.CountSlow()), image_to_command_.SlowAt().c_str(),
               image_to_command_.QuantileUs(0.90), image_to_command_.QuantileUs(0.95));
}

void SimNode::FillJointState(const JointState& j, int64_t stamp, msg::JointState* out) const {
  dds::Stamp(*out, tick_, stamp, "");
  for (int i = 0; i < 6; ++i) {
    out->position()[i] = j.position[i];
    out->velocity()[i] = j.velocity[i];
    out->effort()[i] = j.effort[i];
  }
  out->position()[6] = world_.Jaw_rad();
  out->velocity()[6] = 0.0;
  out->effort()[6] = 0.0;
}

void SimNode::PublishJointState(const JointState& j) {
  FillJointState(j, StampNs(), &js_);
  js_writer_.Write(js_);
}

void SimNode::PublishTick(bool image) {
  const int64_t stamp = StampNs();
  const StepRecord& last = world_.LastStep();
  const TickRecord& t = world_.LastTick();
  // The image first: rendering it, sending it and extracting its features is the longest branch of the loop
  // (camera -> controller -> ik), so the camera starts while the small samples below are still being written
  // (force and supervisor, which they feed, finish well within the camera's time). docs/PERFORMANCE.md.
  if (image) frames_.Publish(MakeImageJob(world_, ecm_.X_WC(), tick_, stamp, lockstep_ && tick_ != 0, spot_status_));

  clock_.mode(lockstep_ ? msg::CLOCK_MODE_LOCKSTEP : msg::CLOCK_MODE_REALTIME);
  clock_.sim_time_ns(static_cast<int64_t>(std::llround(world_.Time_s() * 1e9)));
  hfv::service::SetLogSimTime(clock_.sim_time_ns());
  clock_.steps_per_tick(static_cast<uint32_t>(steps_per_tick_));
  clock_.physics_step_s(step_s_);
  dds::Stamp(clock_, tick_, stamp, "");
  clock_writer_.Write(clock_);

  if (lockstep_) {
    PublishJointState(last.joints);
  } else {
    // The services on the tick take the joints once a tick, not the 1 kHz stream (docs/PERFORMANCE.md).
    FillJointState(last.joints, stamp, &js_tick_);
    js_tick_writer_->Write(js_tick_);
  }

  dds::Stamp(cp_, tick_, stamp, "R");
  CopyPose(last.X_RT, cp_.position_m(), cp_.orientation_xyzw());
  cp_.valid(true);
  cp_writer_.Write(cp_);
  PublishEcm(stamp);

  // Raw wrench: the samples of the steps since the previous tick (none before the first step).
  dds::Stamp(wrench_, tick_, stamp, "S");
  wrench_.sample_period_s(step_s_);
  uint32_t count = 0;
  const double* normals = nullptr;
  if (lockstep_) {
    if (tick_ > 0) {
      count = std::min<uint32_t>(static_cast<uint32_t>(t.samples_n), msg::kMaxWrenchSamples);
      for (uint32_t k = 0; k < count; ++k) SetSample(wrench_.samples()[k], t.wrench_S[k]);
      normals = t.normal_force_n.data();
    }
  } else {
    count = static_cast<uint32_t>(rt_samples_);
    for (uint32_t k = 0; k < count; ++k) SetSample(wrench_.samples()[k], rt_wrench_[k]);
    normals = rt_normal_.data();
  }
  wrench_.count(count);
  wrench_.first_sample_ns(static_cast<int64_t>(std::llround((world_.Time_s() - (count - 1.0) * step_s_) * 1e9)));
  wrench_writer_.Write(wrench_);

  PublishTruth(stamp, count, normals);
  if (!lockstep_) rt_samples_ = 0;
  PublishStatus(stamp);
}

void SimNode::PublishTruth(int64_t stamp, uint32_t count, const double* normals) {
  const StepRecord& last = world_.LastStep();
  dds::Stamp(truth_, tick_, stamp, "W");
  CopyPose(last.X_WT, truth_.X_WT_position_m(), truth_.X_WT_orientation_xyzw());
  const EeLandmarkTruth ee = view_.EeLandmarks(last.X_WT, ecm_.X_WC());
  for (int i = 0; i < 4; ++i) {
    for (int k = 0; k < 3; ++k) truth_.ee_landmarks_C_m()[3 * i + k] = ee.centres_C_m[i][k];
    truth_.ee_landmarks_image_px()[2 * i] = ee.image_px[i].x();
    truth_.ee_landmarks_image_px()[2 * i + 1] = ee.image_px[i].y();
  }
  truth_.penetration_m(last.contact.penetration_m);
  truth_.normal_force_n(last.contact.normal_force_n);
  double lo = last.contact.normal_force_n, hi = lo;
  for (uint32_t k = 0; k < count; ++k) {
    truth_.normal_force_samples_n()[k] = normals[k];
    lo = std::min(lo, normals[k]);
    hi = std::max(hi, normals[k]);
  }
  truth_.sample_count(count);
  truth_.min_normal_force_n(lo);
  truth_.peak_normal_force_n(hi);
  for (int k = 0; k < 3; ++k) {
    truth_.contact_point_W_m()[k] = last.contact.surface_point_W[k];
    truth_.contact_normal_W()[k] = last.contact.normal_W[k];
  }
  truth_.tangential_force_n(last.contact.tangential_force_n);
  CopyPose(ecm_.X_WC(), truth_.X_WC_position_m(), truth_.X_WC_orientation_xyzw());
  // Lockstep: the max over the tick's steps; realtime: the value at the tick's end.
  truth_.peak_tangential_force_n(lockstep_ && tick_ > 0 ? std::max(world_.LastTick().tangential_force_max_n,
                                                                   last.contact.tangential_force_n)
                                                        : last.contact.tangential_force_n);
  truth_writer_.Write(truth_);
}

void SimNode::PublishStatus(int64_t stamp) {
  const CommandGuardStatus& g = world_.GuardStatus();
  dds::Stamp(status_, tick_, stamp, "");
  status_.mode(lockstep_ ? msg::CLOCK_MODE_LOCKSTEP : msg::CLOCK_MODE_REALTIME);
  status_.holding(g.holding);
  uint32_t cause = msg::SIM_HOLD_NONE;
  if (g.holding) {
    cause = foreign_hold_ ? msg::SIM_HOLD_FOREIGN_COMMANDER
            : timed_out_  ? msg::SIM_HOLD_LOCKSTEP_TIMEOUT
            : requested_hold_ ? msg::SIM_HOLD_REQUESTED
                              : msg::SIM_HOLD_WATCHDOG;
  }
  status_.hold_cause(cause);
  status_.hold_started_ns(std::isfinite(g.hold_started_s) ? std::llround(g.hold_started_s * 1e9) : -1);
  for (int i = 0; i < 7; ++i) status_.hold_q()[i] = (i < g.hold_q.size()) ? g.hold_q[i] : 0.0;
  status_.commands_accepted(g.accepted_n);
  status_.commands_clamped(g.clamped_n);
  status_.commands_rejected_non_finite(g.rejected_non_finite_n);
  status_.commands_rejected_out_of_limits(g.rejected_out_of_limits_n);
  status_.commands_rejected_wrong_size(g.rejected_wrong_size_n);
  const ForceGuardStatus& fg = world_.ForceGuardState();
  status_.commands_force_limited(fg.limited_n);
  if (fg.limited_n > force_limited_logged_) {
    // The first cut and then every 30th (about once a second while it keeps pushing).
    if (force_limited_logged_ == 0 || fg.limited_n >= force_limited_logged_ + 30) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn,
                   "hfv-sim: tick %llu: force guard cut back a command pushing into the skin (%llu so far; true "
                   "force %.3f N, guard %.3f N)\n",
                   static_cast<unsigned long long>(tick_), static_cast<unsigned long long>(fg.limited_n),
                   world_.LastStep().contact.normal_force_n, world_.Parameters().force_guard_n);
      force_limited_logged_ = fg.limited_n;
    }
  }
  status_.commands_stale(commands_stale_);
  status_.commands_rejected_step(g.rejected_step_n);
  status_.commands_rejected_foreign(commands_foreign_);
  status_.holds(g.holds_n);
  status_.lockstep_timeouts(lockstep_timeouts_);
  status_.realtime_slips(realtime_slips_);
  const double wall = std::chrono::duration<double>(Clock::now() - wall_start_).count();
  status_.real_time_factor(wall > 0.0 ? world_.Time_s() / wall : 0.0);
  status_writer_.Write(status_);
  const uint64_t rejected = g.rejected_non_finite_n + g.rejected_out_of_limits_n + g.rejected_wrong_size_n +
                            g.rejected_step_n + commands_foreign_;
  heartbeat_.Publish(tick_, stamp, g.holding ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE,
                     g.holding ? msg::HOLD_STALE_INPUT : msg::HOLD_NONE, tick_,
                     command_reader_.BadSamples() + colours_reader_.BadSamples(),
                     command_reader_.counters().deadline_misses.load(), rejected);
}

int RunSim(const service::Startup& startup, const SimRunOptions& options) {
  SimNode node(startup, options);
  return node.Run();
}

}  // namespace hfv::sim
