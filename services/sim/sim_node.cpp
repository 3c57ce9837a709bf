#include "sim/sim_node.hpp"

#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "config/config.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "model/model.hpp"
#include "render/render.hpp"
#include "service/heartbeat.hpp"
#include "sim/scene_view.hpp"
#include "sim/world.hpp"
#include "service/log.hpp"

namespace hfv::sim {
namespace {

using Clock = std::chrono::steady_clock;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;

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

render::RendererParams MakeRendererParams(const config::System& s, const model::Scene& scene) {
  render::RendererParams r;
  r.intrinsics = scene.intrinsics;
  r.noise.noise_sigma_grey = s.camera().noise_sigma_grey();
  r.noise.blur_sigma_px = s.camera().blur_sigma_px();
  r.noise.seed = s.sim().random_seed();
  return r;
}

void CopyPose(const frames::Pose& X, std::array<double, 3>& p, std::array<double, 4>& q) {
  frames::ToPositionQuaternion(X, p.data(), q.data());
}

// Realtime latency from an image's stamp to the step that applies the joint command computed from it (the
// command's header carries the image's tick): 10 us bins up to 100 ms, beyond that only counted and the maximum.
class LatencyHistogram {
 public:
  /// One latency; `at` says where it happened (the tick), kept for the largest.
  void Add(int64_t ns, uint64_t at = 0) {
    const int64_t bin = std::max<int64_t>(0, ns) / kBinNs;
    bins_[static_cast<size_t>(std::min<int64_t>(bin, kBins - 1))]++;
    n_++;
    if (ns > max_ns_) {
      max_ns_ = ns;
      max_at_ = at;
    }
    if (ns >= kSlowNs && slow_n_ < slow_at_.size()) slow_at_[slow_n_++] = at;
    if (n_ > 1) max_later_ns_ = std::max(max_later_ns_, ns);
  }
  /// The maximum of all but the first (the first command of a run pays for the services' first-time work).
  double MaxAfterFirstUs() const { return max_later_ns_ * 1e-3; }
  /// Where the first latencies of kSlowNs or more happened (at most 8), as "a, b, c".
  std::string SlowAt() const {
    std::string list;
    for (size_t i = 0; i < slow_n_; ++i) list += (i ? ", " : "") + std::to_string(slow_at_[i]);
    return list;
  }
  static constexpr int64_t kSlowNs = 10'000'000;
  uint64_t Count() const { return n_; }
  uint64_t MaxAt() const { return max_at_; }
  /// How many were kSlowNs or more (to the bin's resolution, 10 us).
  uint64_t CountSlow() const {
    uint64_t over = 0;
    for (int64_t i = kSlowNs / kBinNs; i < kBins; ++i) over += bins_[static_cast<size_t>(i)];
    return over;
  }
  /// Upper edge of the bin holding quantile q (0..1) [us]; the maximum for the overflow bin.
  double QuantileUs(double q) const {
    if (n_ == 0) return 0.0;
    const uint64_t rank = static_cast<uint64_t>(std::ceil(q * static_cast<double>(n_)));
    uint64_t seen = 0;
    for (int i = 0; i < kBins; ++i) {
      seen += bins_[static_cast<size_t>(i)];
      if (seen >= std::max<uint64_t>(rank, 1)) return i == kBins - 1 ? MaxUs() : (i + 1) * kBinNs * 1e-3;
    }
    return MaxUs();
  }
  double MaxUs() const { return max_ns_ * 1e-3; }

 private:
  static constexpr int64_t kBinNs = 10000;
  static constexpr int kBins = 10001;
  std::array<uint64_t, kBins> bins_{};
  uint64_t n_ = 0;
  int64_t max_ns_ = 0;
  uint64_t max_at_ = 0;
  int64_t max_later_ns_ = 0;
  std::array<uint64_t, 8> slow_at_{};
  size_t slow_n_ = 0;
};

class SimNode {
 public:
  SimNode(const service::Startup& startup, const SimRunOptions& options)
      : startup_(startup),
        options_(options),
        lockstep_(startup.clock_mode == "lockstep"),
        scene_(startup.config),
        world_(scene_.psm, MakeWorldParameters(startup, scene_)),
        view_(MakeSceneViewParameters(startup.config, scene_)),
        renderer_(MakeRendererParams(startup.config, scene_)),
        participant_(service::ParticipantOptionsFor(startup, "hfv-sim")),
        heartbeat_(participant_, "sim"),
        clock_writer_(participant_, topics::kClock, participant_.Profile(QosClass::kStatus)),
        js_writer_(participant_, topics::kMeasuredJs, participant_.Profile(QosClass::kSensor)),
        cp_writer_(participant_, topics::kMeasuredCp, participant_.Profile(QosClass::kSensor)),
        wrench_writer_(participant_, topics::kRawWrench, participant_.Profile(QosClass::kSensor)),
        image_writer_(participant_, topics::kImage, participant_.Profile(QosClass::kImage)),
        truth_writer_(participant_, topics::kGroundTruth, participant_.Profile(QosClass::kStatus)),
        status_writer_(participant_, topics::kSimStatus, participant_.Profile(QosClass::kStatus)),
        command_reader_(participant_, topics::kServoJp, participant_.Profile(QosClass::kCommand), 256),
        colours_reader_(participant_, topics::kLandmarkColours, participant_.Profile(QosClass::kState), 64),
        operator_reader_(participant_, topics::kOperator, participant_.Profile(QosClass::kState), 16),
        heartbeat_reader_(std::make_unique<dds::Reader<msg::HeartbeatPubSubType>>(
            participant_, topics::kHeartbeat, participant_.Profile(QosClass::kStatus), 1024)) {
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
    spot_count_ = static_cast<int>(scene_.truth.X_WS.size());
    fallback_image_ = std::make_unique<msg::CameraImage>();
    for (const config::Occlusion& o : startup.config.sim().inject_occlusion()) {
      OcclusionWindow w;
      w.start_s = o.start_s();
      w.end_s = o.start_s() + o.duration_s();
      for (uint32_t i : o.landmark()) w.mask |= 1u << i;
      occlusions_.push_back(w);
    }
  }

  int Run() {
    WarmUpRenderer();
    if (lockstep_) {
      if (!AwaitStartGate()) return service::StopRequested() ? 0 : 1;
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
    return 0;
  }

 private:
  int64_t StampNs() const {
    return lockstep_ ? static_cast<int64_t>(std::llround(world_.Time_s() * 1e9)) : SteadyNowNs();
  }

  // ----- start gate (lockstep) -----
  bool AwaitStartGate() {
    const auto deadline = Clock::now() + std::chrono::duration<double>(options_.await_timeout_s);
    std::map<std::string, uint32_t> state;
    std::map<std::string, uint64_t> writer_of;  // the heartbeat writer each name was first heard from
    std::set<std::string> shared;               // awaited names heard from more than one writer (logged once)
    auto last_report = Clock::now() - std::chrono::seconds(10);
    auto want = [&](const std::string& name) {
      return std::find(options_.await_services.begin(), options_.await_services.end(), name) !=
             options_.await_services.end();
    };
    for (;;) {
      msg::Heartbeat hb;
      dds::ReceiveInfo info;
      while (heartbeat_reader_->Pop(hb, &info)) {
        const std::string name = service::ServiceName(hb);
        state[name] = hb.state();
        const uint64_t first = writer_of.emplace(name, info.writer).first->second;
        if (first != info.writer && want(name) && shared.insert(name).second) {
          hfv::service::Logf(hfv::service::LogLevel::kWarn,
                       "hfv-sim: lockstep start: the heartbeat '%s' comes from two participants (a restart, or two "
                       "processes or observers under one name); the ACTIVE of either opens the gate\n",
                       name.c_str());
        }
      }
      std::string missing;
      for (const std::string& name : options_.await_services) {
        auto it = state.find(name);
        if (it == state.end() || it->second == msg::SERVICE_STARTING) missing += (missing.empty() ? "" : ", ") + name;
      }
      // Endpoints of the awaited services that the sim itself must have matched before tick 0.
      if (want("ik") && command_reader_.counters().matched.load() < 1) missing += " (ik's joint command writer)";
      if (want("camera") && image_writer_.counters().matched.load() < 1) missing += " (camera's image reader)";
      if (want("force") && wrench_writer_.counters().matched.load() < 1) missing += " (force's wrench reader)";
      if (want("supervisor") && colours_reader_.counters().matched.load() < 1) {
        missing += " (supervisor's landmark colours writer)";
      }
      if (missing.empty()) return true;
      if (service::StopRequested()) return false;
      if (Clock::now() > deadline) {
        hfv::service::Logf(hfv::service::LogLevel::kError, "hfv-sim: lockstep start: gave up after %.0f s waiting for: %s\n",
                     options_.await_timeout_s, missing.c_str());
        return false;
      }
      if (Clock::now() - last_report > std::chrono::seconds(5)) {
        hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-sim: lockstep start: waiting for %s\n", missing.c_str());
        last_report = Clock::now();
      }
      heartbeat_.Publish(0, StampNs(), msg::SERVICE_STARTING, msg::HOLD_STARTUP, 0, 0, 0, 0);
      service::SleepUnlessStopped(std::chrono::milliseconds(50));
    }
  }

  // ----- lockstep -----
  void RunLockstep() {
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
      ++tick_;
    }
  }

  void ApplyCommand(const msg::JointCommand& cmd) {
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

  // ----- one commander -----
  // Whether a PSM1/servo_jp sample comes from the commander. The first writer whose command is usable (`usable`:
  // of the current tick in lockstep) is latched, by GUID. The latch is released when that writer is no longer
  // matched (its process ended) or has gone silent long enough for the watchdog to hold the arm (a restarted
  // hfv-ik then re-enters through the hold); never while held for a refused writer. A sample of any other
  // writer is refused and counted, and the arm is held (SIM_HOLD_FOREIGN_COMMANDER, the writer named in
  // hfv/sim_status) until the operator clears it (OPERATOR_CLEAR_COMMANDER on hfv/operator).
  bool FromCommander(const dds::ReceiveInfo& info, bool usable) {
    if (commander_latched_ && info.writer != commander_ && !foreign_hold_) {
      const CommandGuardStatus& g = world_.GuardStatus();
      const bool silent = g.holding && !requested_hold_ && world_.Time_s() - g.last_command_s >= world_.Parameters().watchdog_s;
      if (!command_reader_.WriterMatched(commander_) || silent) {
        hfv::service::Logf(hfv::service::LogLevel::kWarn,
                           "hfv-sim: tick %llu: the commander (pid16 %ld, writer %s) %s: its latch is released\n",
                           static_cast<unsigned long long>(tick_), dds::GuidPid(commander_guid_),
                           dds::GuidText(commander_guid_).c_str(),
                           silent ? "has been silent for the watchdog's time (the arm holds)" : "left");
        commander_latched_ = false;
      }
    }
    if (!commander_latched_ && !foreign_hold_) {
      if (!usable) return true;  // judged (as stale) by the caller; not latched on it
      commander_latched_ = true;
      commander_ = info.writer;
      commander_guid_ = info.writer_guid;
      hfv::service::Logf(hfv::service::LogLevel::kInfo, "hfv-sim: tick %llu: commander latched: pid16 %ld, writer %s\n",
                         static_cast<unsigned long long>(tick_), dds::GuidPid(info.writer_guid),
                         dds::GuidText(info.writer_guid).c_str());
      return true;
    }
    if (commander_latched_ && info.writer == commander_) return true;
    commands_foreign_++;
    const std::string name = "pid16 " + std::to_string(dds::GuidPid(info.writer_guid)) + ", writer " +
                             dds::GuidText(info.writer_guid);
    std::snprintf(status_.foreign_commander().data(), status_.foreign_commander().size(), "%s", name.c_str());
    if (!foreign_hold_) {
      foreign_hold_ = true;
      operator_id_at_hold_ = operator_last_id_;
      world_.HoldNow();
      hfv::service::Logf(hfv::service::LogLevel::kError,
                         "hfv-sim: tick %llu: refused PSM1/servo_jp from a second writer (%s; the commander is pid %ld, "
                         "writer %s): the arm holds until the operator clears it (hfv-monitor pub clear-commander)\n",
                         static_cast<unsigned long long>(tick_), name.c_str(), dds::GuidPid(commander_guid_),
                         dds::GuidText(commander_guid_).c_str());
    }
    return false;
  }

  // hfv/operator: OPERATOR_CLEAR_COMMANDER newer than the hold ends a foreign-commander hold and releases the
  // latch (the next usable command's writer is latched). Other actions are the supervisor's.
  void TakeOperatorRequests() {
    msg::OperatorCommand c;
    while (operator_reader_.Pop(c)) {
      operator_last_id_ = std::max(operator_last_id_, c.request_id());
      if (c.action() != msg::OPERATOR_CLEAR_COMMANDER) continue;
      const auto& o = c.origin();
      const std::string origin(o.data(), strnlen(o.data(), o.size()));
      if (!foreign_hold_ || c.request_id() <= operator_id_at_hold_) {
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

  void ApplyColours(const msg::LandmarkColours& c) {
    const int n = static_cast<int>(std::min<uint32_t>(c.spot_count(), msg::kMaxSpots));
    for (int i = 0; i < n; ++i) spot_status_[i] = c.spots()[i];
    colours_tick_ = static_cast<int64_t>(c.header().tick());
  }

  // Realtime: the newest colours.
  void UpdateColours() {
    msg::LandmarkColours c;
    while (colours_reader_.Pop(c)) ApplyColours(c);
  }

  // Lockstep: the image of tick n shows the colours the supervisor decided at tick n-1 (it publishes them with
  // directive(n-1), so they exist before command(n-1) does), whatever their delivery delay: two runs render the
  // same images. Without a supervisor (no colours writer matched), or while timed out, the sim does not wait.
  void AwaitColours(Clock::time_point until) {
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

  // ----- realtime -----
  void RunRealtime() {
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
    render_thread_ = std::thread([this] { RenderLoop(); });
    struct JoinRender {
      SimNode* node;
      ~JoinRender() { node->StopRenderThread(); }
    } join_render{this};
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
        const ImageStamp& from = image_stamps_[cmd.header().tick() % image_stamps_.size()];
        if (from.tick == cmd.header().tick() && from.stamp_ns >= 0) {
          image_to_command_.Add(SteadyNowNs() - from.stamp_ns, cmd.header().tick());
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
      world_.Step();  // the arm and the jaw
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

  // Achieved rates and the image -> command latency of a realtime run (read by deploy/bench from the log).
  void PrintRealtimeRates() const {
    const double wall = std::chrono::duration<double>(Clock::now() - wall_start_).count();
    auto hz = [&](uint64_t n) { return wall > 0.0 ? static_cast<double>(n) / wall : 0.0; };
    hfv::service::Logf(hfv::service::LogLevel::kInfo,
                 "hfv-sim: realtime rates over %.3f s: physics %.2f Hz (%llu steps), images %.3f Hz, commands "
                 "applied %.3f Hz (%llu without a known image), slips %llu, frames replaced before rendering %llu\n",
                 wall, hz(rt_steps_), static_cast<unsigned long long>(rt_steps_), hz(images_.load()), hz(rt_commands_),
                 static_cast<unsigned long long>(rt_commands_without_image_),
                 static_cast<unsigned long long>(realtime_slips_), static_cast<unsigned long long>(frames_replaced_));
    hfv::service::Logf(hfv::service::LogLevel::kInfo,
                 "hfv-sim: realtime image->command latency: n %llu p50_us %.0f p99_us %.0f max_us %.0f (image tick %llu "
                 "of %llu images), max_after_first_us %.0f, over 10 ms: %llu (image ticks %s)\n",
                 static_cast<unsigned long long>(image_to_command_.Count()), image_to_command_.QuantileUs(0.5),
                 image_to_command_.QuantileUs(0.99), image_to_command_.MaxUs(),
                 static_cast<unsigned long long>(image_to_command_.MaxAt()),
                 static_cast<unsigned long long>(images_.load()), image_to_command_.MaxAfterFirstUs(),
                 static_cast<unsigned long long>(image_to_command_.CountSlow()), image_to_command_.SlowAt().c_str());
  }

  // ----- publication -----
  void PublishJointState(const JointState& j) {
    dds::Stamp(js_, tick_, StampNs(), "");
    for (int i = 0; i < 6; ++i) {
      js_.position()[i] = j.position[i];
      js_.velocity()[i] = j.velocity[i];
      js_.effort()[i] = j.effort[i];
    }
    js_.position()[6] = world_.Jaw_rad();
    js_.velocity()[6] = 0.0;
    js_.effort()[6] = 0.0;
    js_writer_.Write(js_);
  }

  void PublishTick(bool image) {
    const int64_t stamp = StampNs();
    const StepRecord& last = world_.LastStep();
    const TickRecord& t = world_.LastTick();
    // The image first: rendering it, sending it and extracting its features is the longest branch of the loop
    // (camera -> controller -> ik), so the camera starts while the small samples below are still being written
    // (force and supervisor, which they feed, finish well within the camera's time). docs/PERFORMANCE.md.
    if (image) PublishImage(stamp);

    clock_.mode(lockstep_ ? msg::CLOCK_MODE_LOCKSTEP : msg::CLOCK_MODE_REALTIME);
    clock_.sim_time_ns(static_cast<int64_t>(std::llround(world_.Time_s() * 1e9)));
    hfv::service::SetLogSimTime(clock_.sim_time_ns());
    clock_.steps_per_tick(static_cast<uint32_t>(steps_per_tick_));
    clock_.physics_step_s(step_s_);
    dds::Stamp(clock_, tick_, stamp, "");
    clock_writer_.Write(clock_);

    if (lockstep_) PublishJointState(last.joints);

    dds::Stamp(cp_, tick_, stamp, "R");
    CopyPose(last.X_RT, cp_.position_m(), cp_.orientation_xyzw());
    cp_.valid(true);
    cp_writer_.Write(cp_);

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

  static void SetSample(msg::WrenchSample& out, const Wrench& w) {
    for (int i = 0; i < 3; ++i) {
      out.force_n()[i] = w[i];
      out.torque_nm()[i] = w[3 + i];
    }
  }

  void PublishTruth(int64_t stamp, uint32_t count, const double* normals) {
    const StepRecord& last = world_.LastStep();
    dds::Stamp(truth_, tick_, stamp, "W");
    CopyPose(last.X_WT, truth_.X_WT_position_m(), truth_.X_WT_orientation_xyzw());
    const EeLandmarkTruth ee = view_.EeLandmarks(last.X_WT);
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
    // Lockstep: the max over the tick's steps; realtime: the value at the tick's end.
    truth_.peak_tangential_force_n(lockstep_ && tick_ > 0 ? std::max(world_.LastTick().tangential_force_max_n,
                                                                     last.contact.tangential_force_n)
                                                          : last.contact.tangential_force_n);
    truth_writer_.Write(truth_);
  }

  // What one frame shows, taken on the physics thread: the image of tick `tick`.
  struct ImageJob {
    uint64_t tick = 0;
    int64_t stamp = 0;
    double t_s = 0.0;
    std::array<frames::Pose, kinematics::kMaxJoints> X_WL{};
    frames::Pose X_WT = frames::Pose::Identity();
    std::array<uint32_t, msg::kMaxSpots> spot_status{};
  };

  /// The links' poses as Bullet has them now.
  std::array<frames::Pose, kinematics::kMaxJoints> BulletLinkFrames() const {
    std::array<frames::Pose, kinematics::kMaxJoints> X_WL{};
    for (int i = 0; i < world_.Model().NumJoints(); ++i) X_WL[i] = world_.BulletLinkFrame_W(i);
    return X_WL;
  }

  ImageJob MakeImageJob(int64_t stamp) {
    ImageJob job;
    job.tick = tick_;
    job.stamp = stamp;
    job.t_s = world_.Time_s();
    job.X_WL = (!lockstep_ || tick_ == 0) ? BulletLinkFrames() : world_.LastTick().X_WL;
    job.X_WT = world_.LastStep().X_WT;
    job.spot_status = spot_status_;
    image_stamps_[tick_ % image_stamps_.size()] = ImageStamp{tick_, stamp};
    return job;
  }

  void PublishImage(int64_t stamp) {
    if (lockstep_) {
      RenderAndPublish(MakeImageJob(stamp));
      return;
    }
    // Realtime: hand the frame to the render thread; a frame it has not started yet is replaced by the newer one.
    {
      std::lock_guard<std::mutex> lock(render_mutex_);
      if (render_job_pending_) frames_replaced_++;
      render_job_ = MakeImageJob(stamp);
      render_job_pending_ = true;
    }
    render_cv_.notify_one();
  }

  void RenderLoop() {
    for (;;) {
      ImageJob job;
      {
        std::unique_lock<std::mutex> lock(render_mutex_);
        render_cv_.wait(lock, [&] { return render_job_pending_ || render_stop_; });
        if (render_stop_) return;
        job = render_job_;
        render_job_pending_ = false;
      }
      RenderAndPublish(job);
    }
  }

  void StopRenderThread() {
    {
      std::lock_guard<std::mutex> lock(render_mutex_);
      render_stop_ = true;
    }
    render_cv_.notify_one();
    if (render_thread_.joinable()) render_thread_.join();
  }

  // The first frame drawn costs some 30 ms more than the next (realtime, measured from the render call: 31 ms,
  // then 2.9, 0.9, 0.6 ms; one-time work in the renderer and OpenCV), and in realtime it made the run's first
  // image -> command its worst. One frame of the start pose drawn into the fallback image before tick 0 pays
  // it; what the renderer draws does not depend on what it drew before.
  void WarmUpRenderer() {
    view_.Compose(BulletLinkFrames(), world_.LastStep().X_WT, spot_status_.data(), spot_count_, &render_scene_);
    const int w = static_cast<int>(startup_.config.camera().width_px());
    const int h = static_cast<int>(startup_.config.camera().height_px());
    cv::Mat scratch(h, w, CV_8UC3, fallback_image_->data().data(), static_cast<size_t>(3 * w));
    renderer_.Render(render_scene_, 0, &scratch);
  }

  // Composes, renders and sends one frame (lockstep: on the sim's thread; realtime: on the render thread only).
  void RenderAndPublish(const ImageJob& job) {
    // Injected occlusions (sim.inject_occlusion): the end-effector landmarks hidden at this image's sim time.
    uint32_t hidden = 0;
    for (const OcclusionWindow& w : occlusions_) {
      if (job.t_s >= w.start_s - 1e-9 && job.t_s < w.end_s - 1e-9) hidden |= w.mask;
    }
    if (hidden != occluded_mask_) {
      hfv::service::Logf(hfv::service::LogLevel::kWarn, "hfv-sim: tick %llu (%.3f s): end-effector landmarks hidden by an injected occlusion: "
                           "mask 0x%x (was 0x%x)\n",
                   static_cast<unsigned long long>(job.tick), job.t_s, hidden, occluded_mask_);
      occluded_mask_ = hidden;
    }
    view_.Compose(job.X_WL, job.X_WT, job.spot_status.data(), spot_count_, &render_scene_, hidden);
    const int w = static_cast<int>(startup_.config.camera().width_px());
    const int h = static_cast<int>(startup_.config.camera().height_px());
    const uint64_t frame_index = job.tick;
    images_++;
    image_writer_.WriteLoaned(
        [&](msg::CameraImage& img) {
          dds::Stamp(img, job.tick, job.stamp, "C");
          img.width(static_cast<uint32_t>(w));
          img.height(static_cast<uint32_t>(h));
          img.step(static_cast<uint32_t>(3 * w));
          img.encoding(msg::ENCODING_RGB8);
          cv::Mat view(h, w, CV_8UC3, img.data().data(), static_cast<size_t>(3 * w));
          renderer_.Render(render_scene_, frame_index, &view);
        },
        *fallback_image_);
  }

  void PublishStatus(int64_t stamp) {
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

  const service::Startup& startup_;
  SimRunOptions options_;
  bool lockstep_;
  model::Scene scene_;
  World world_;
  SceneView view_;
  render::ParallelRenderer renderer_;  // two threads: the frame is on the loop's critical path (docs/PERFORMANCE.md)
  dds::Participant participant_;
  service::HeartbeatPublisher heartbeat_;
  dds::Writer<msg::ClockPubSubType> clock_writer_;
  dds::Writer<msg::JointStatePubSubType> js_writer_;
  dds::Writer<msg::CartesianPosePubSubType> cp_writer_;
  dds::Writer<msg::RawWrenchPubSubType> wrench_writer_;
  dds::Writer<msg::CameraImagePubSubType> image_writer_;
  dds::Writer<msg::GroundTruthPubSubType> truth_writer_;
  dds::Writer<msg::SimStatusPubSubType> status_writer_;
  dds::Reader<msg::JointCommandPubSubType> command_reader_;
  dds::Reader<msg::LandmarkColoursPubSubType> colours_reader_;
  dds::Reader<msg::OperatorCommandPubSubType> operator_reader_;
  // One commander (FromCommander): the latched writer of PSM1/servo_jp, and the hold for a refused one.
  bool commander_latched_ = false;
  uint64_t commander_ = 0;
  std::array<uint8_t, 16> commander_guid_{};
  bool foreign_hold_ = false;
  uint64_t commands_foreign_ = 0;
  uint64_t operator_last_id_ = 0, operator_id_at_hold_ = 0;
  int operator_poll_ = 0;
  int64_t colours_tick_ = -1;   // tick of the colours applied last
  uint64_t colours_late_ = 0;   // lockstep: colours of tick n-1 not there within the wall timeout
  std::unique_ptr<dds::Reader<msg::HeartbeatPubSubType>> heartbeat_reader_;  // lockstep start gate only

  int steps_per_tick_ = 33;
  double step_s_ = 1e-3, tick_s_ = 0.033;
  uint64_t tick_ = 0;
  bool timed_out_ = false;
  bool requested_hold_ = false;
  uint64_t commands_stale_ = 0, lockstep_timeouts_ = 0, realtime_slips_ = 0;
  uint64_t force_limited_logged_ = 0;  // force-guard cuts at the last log line
  struct OcclusionWindow {
    double start_s = 0.0, end_s = 0.0;  // sim time, [start, end)
    uint32_t mask = 0;                  // bit i: end-effector landmark i hidden
  };
  std::vector<OcclusionWindow> occlusions_;  // sim.inject_occlusion
  uint32_t occluded_mask_ = 0;               // the landmarks hidden in the last image
  Clock::time_point wall_start_ = Clock::now();
  std::array<uint32_t, msg::kMaxSpots> spot_status_{};
  int spot_count_ = 0;
  render::Scene render_scene_;
  std::array<Wrench, msg::kMaxWrenchSamples> rt_wrench_{};
  std::array<double, msg::kMaxWrenchSamples> rt_normal_{};
  int rt_samples_ = 0;
  struct ImageStamp {
    uint64_t tick = 0;
    int64_t stamp_ns = -1;
  };
  std::array<ImageStamp, 64> image_stamps_{};  // the stamps of the last images, by tick
  std::atomic<uint64_t> images_{0};
  uint64_t rt_steps_ = 0, rt_commands_ = 0, rt_commands_without_image_ = 0;
  // Realtime render thread: one pending frame at most (the newest), handed over under render_mutex_.
  std::thread render_thread_;
  std::mutex render_mutex_;
  std::condition_variable render_cv_;
  ImageJob render_job_;
  bool render_job_pending_ = false, render_stop_ = false;
  uint64_t frames_replaced_ = 0;  // frames the physics thread replaced before the render thread took them
  LatencyHistogram image_to_command_;
  msg::Clock clock_;
  msg::JointState js_;
  msg::CartesianPose cp_;
  msg::RawWrench wrench_;
  msg::GroundTruth truth_;
  msg::SimStatus status_;
  std::unique_ptr<msg::CameraImage> fallback_image_;
};

}  // namespace

int RunSim(const service::Startup& startup, const SimRunOptions& options) {
  SimNode node(startup, options);
  return node.Run();
}

}  // namespace hfv::sim
