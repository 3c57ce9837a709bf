#include "supervisor_node.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <stdexcept>
#include <cstdio>
#include <cstring>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <thread>

#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "model/supervisor_params.hpp"
#include "service/log.hpp"

namespace hfv::supervisor_service {

namespace msg = hfv::msg;
namespace sup = hfv::supervisor;
using hfv::dds::QosClass;
using namespace std::chrono_literals;

// The library takes its wire values from enums/wire_enums.hpp (checked against the IDL by wire_enums_test).
static_assert(sup::kMaxSpots == msg::kMaxSpots);
static_assert(hfv::journal::PAUSE == msg::OPERATOR_PAUSE && hfv::journal::RESUME == msg::OPERATOR_RESUME &&
              hfv::journal::SKIP_SPOT == msg::OPERATOR_SKIP_SPOT && hfv::journal::ABORT == msg::OPERATOR_ABORT);

namespace {

bool FiniteStatus(const msg::ControlStatus& s) {
  return std::isfinite(s.servo_error_px_rms()) && std::isfinite(s.force_n()) && std::isfinite(s.force_error_n());
}

int64_t MonotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Every line in the services' one format (common/service/log.hpp): wall time, sim time, level, program.
void Log(const std::string& line, hfv::service::LogLevel level = hfv::service::LogLevel::kInfo) {
  hfv::service::Log(level, "hfv-supervisor", line);
}

}  // namespace

Options ParseOptions(const std::vector<std::string>& extra) {
  Options options;
  for (size_t i = 0; i + 1 < extra.size(); i += 2) {
    if (extra[i] == "--journal") options.journal_dir = extra[i + 1];
    if (extra[i] == "--inject-journal-error") {
      const std::string& v = extra[i + 1];
      const size_t colon = v.find(':');
      const std::string name = v.substr(0, colon);
      char* end = nullptr;
      const char* n = colon == std::string::npos ? "" : v.c_str() + colon + 1;
      const long long after = std::strtoll(n, &end, 10);
      options.inject_journal_errno = name == "ENOSPC" ? ENOSPC : name == "EIO" ? EIO : 0;
      if (options.inject_journal_errno == 0 || end == n || *end != '\0' || after < 0) {
        throw std::invalid_argument("--inject-journal-error '" + v + "': expected ENOSPC:N or EIO:N, N >= 0");
      }
      options.inject_journal_after = static_cast<uint64_t>(after);
    }
    if (extra[i] == "--startup-timeout-s") {
      char* end = nullptr;
      options.startup_timeout_s = std::strtod(extra[i + 1].c_str(), &end);
      if (end == extra[i + 1].c_str() || *end != '\0' || !(options.startup_timeout_s > 0)) {
        throw std::invalid_argument("--startup-timeout-s '" + extra[i + 1] + "': expected a positive number of seconds");
      }
    }
  }
  return options;
}

Supervisor::Supervisor(const hfv::service::Startup& startup, Options options)
    : startup_(startup), options_(std::move(options)), service_state_(msg::SERVICE_STARTING) {
  try {
    params_ = hfv::model::MakeSupervisorParams(startup.config);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("bad config '" + startup.options.config_path + "': " + e.what());
  }
  // The journal first: a corrupt one stops the process before it publishes anything.
  sequencer_ = std::make_unique<sup::Sequencer>(params_, options_.journal_dir);
  const auto& report = sequencer_->open_report();
  std::ostringstream s;
  s << "journal " << sequencer_->journal_path() << ": " << report.records_replayed << " records replayed";
  if (report.torn_tail) s << "; torn tail cut off (" << report.torn_reason << ")";
  const auto& progress = sequencer_->machine().progress();
  if (progress.started) {
    s << "; resuming: " << progress.DoneCount() << " done, " << progress.FailedCount() << " failed, next spot "
      << progress.NextPendingSpot();
    if (progress.unconfirmed_stitch >= 0) s << ", stitch of spot " << progress.unconfirmed_stitch << " unconfirmed";
  } else {
    s << "; new run of " << params_.spot_count << " spots";
  }
  Log(s.str());
  if (options_.inject_journal_errno != 0) {
    sequencer_->InjectJournalFailure(options_.inject_journal_errno, options_.inject_journal_after);
    Log("fault injection: journal append #" + std::to_string(options_.inject_journal_after + 1) +
            " from now fails with " + std::strerror(options_.inject_journal_errno),
        hfv::service::LogLevel::kWarn);
  }

  participant_ = std::make_unique<hfv::dds::Participant>(hfv::service::ParticipantOptionsFor(startup, "hfv-supervisor"));
  auto& p = *participant_;
  namespace t = hfv::dds::topics;
  clock_ = std::make_unique<hfv::dds::Reader<msg::ClockPubSubType>>(p, t::kClock, 256);
  status_ = std::make_unique<hfv::dds::Reader<msg::ControlStatusPubSubType>>(p, t::kControlStatus, 256, FiniteStatus);
  wrench_ = std::make_unique<hfv::dds::Reader<msg::FilteredWrenchPubSubType>>(p, t::kMeasuredCf, 0);
  heartbeats_ = std::make_unique<hfv::dds::Reader<msg::HeartbeatPubSubType>>(p, t::kHeartbeat, 4096);
  operator_ = std::make_unique<hfv::dds::Reader<msg::OperatorCommandPubSubType>>(p, t::kOperator, 16);
  last_operator_request_ = sequencer_->machine().progress().last_operator_request;
  directive_ = std::make_unique<hfv::dds::Writer<msg::DirectivePubSubType>>(p, t::kDirective);
  colours_ = std::make_unique<hfv::dds::Writer<msg::LandmarkColoursPubSubType>>(p, t::kLandmarkColours);
  task_state_ = std::make_unique<hfv::dds::Writer<msg::TaskStatePubSubType>>(p, t::kTaskState);
  operating_state_ = std::make_unique<hfv::dds::Writer<msg::TaskStatePubSubType>>(p, t::kOperatingState);
  heartbeat_ = std::make_unique<hfv::service::HeartbeatPublisher>(p, "supervisor");
}

Supervisor::~Supervisor() {
  // Writers and readers before the participant.
  heartbeat_.reset();
  operator_.reset();
  operating_state_.reset();
  task_state_.reset();
  colours_.reset();
  directive_.reset();
  heartbeats_.reset();
  wrench_.reset();
  status_.reset();
  clock_.reset();
  participant_.reset();
}

sup::StatusSample Supervisor::ToSample(const msg::ControlStatus& s) {
  sup::StatusSample x;
  x.present = true;
  x.mode = static_cast<sup::Mode>(s.mode());
  x.target_spot = s.target_spot();
  x.servo_error_px = s.servo_error_px_rms();
  x.force_n = s.force_n();
  x.in_contact = s.in_contact();
  x.converged = s.converged();
  x.holding = s.holding();
  x.hold_reason = s.hold_reason();
  return x;
}

void Supervisor::TakeOperatorRequest(sup::StepInput* in) {
  msg::OperatorCommand c;
  while (operator_->Pop(c)) {
    if (c.request_id() <= last_operator_request_) continue;  // seen (or journalled before a restart)
    last_operator_request_ = c.request_id();
    if (c.action() == msg::OPERATOR_CLEAR_COMMANDER) continue;  // hfv-sim's request, not the task's
    const auto& o = c.origin();
    operator_origin_.assign(o.data(), strnlen(o.data(), o.size()));
    in->request.action = c.action();
    in->request.request_id = c.request_id();
    in->request.origin = operator_origin_.c_str();
    Log("operator request " + std::to_string(c.request_id()) + " (action " + std::to_string(c.action()) + ") from " +
        operator_origin_);
    return;  // one per tick; the rest stay queued
  }
}

void Supervisor::PublishHeartbeat(uint64_t tick, int64_t stamp_ns, bool force) {
  const auto now = std::chrono::steady_clock::now();
  if (!force && now - last_heartbeat_ < 250ms) return;
  last_heartbeat_ = now;
  heartbeat_->Publish(tick, stamp_ns, service_state_, out_.hold_reason, ticks_,
                      status_->BadSamples() + clock_->BadSamples(), status_timeouts_, 0);
}

void Supervisor::CheckServices(sup::StepInput* in) {
  if (PollServices() && in->inputs_healthy) {
    in->inputs_healthy = false;
    in->unhealthy_reason = msg::HOLD_SERVICE_MISSING;
  }
  if (!mismatch_service_.empty() && in->inputs_healthy) {
    in->inputs_healthy = false;
    in->unhealthy_reason = msg::HOLD_CONFIG_MISMATCH;
  }
}

bool Supervisor::PollServices() {
  const auto now = std::chrono::steady_clock::now();
  if (!services_) {
    static const std::vector<std::string> kCritical{"sim", "camera", "force", "controller", "ik"};
    services_ = std::make_unique<hfv::service::HeartbeatMonitor>(
        kCritical, std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                       std::chrono::duration<double>(startup_.config.task().heartbeat_timeout_s())),
        now);
  }
  msg::Heartbeat hb;
  hfv::dds::ReceiveInfo info;
  while (heartbeats_->Pop(hb, &info)) {
    const std::string name = hfv::service::ServiceName(hb);
    services_->Seen(name, hb.pid(), hb.state(), info.received);
    if (services_->Count(name) > 0) digests_[name] = hb.config_digest();  // critical services only
  }
  // Every critical service must run the config this supervisor runs (its heartbeat's digest; 0: not told).
  std::string mismatch;
  for (const auto& [name, digest] : digests_) {
    if (digest != 0 && digest != startup_.config_digest) {
      mismatch = name;
      break;
    }
  }
  if (mismatch != mismatch_service_) {
    if (mismatch.empty()) {
      Log("hfv-" + mismatch_service_ + " runs this supervisor's config again", hfv::service::LogLevel::kInfo);
    } else {
      char text[160];
      std::snprintf(text, sizeof text, "hfv-%s runs another config (digest %016llx, this supervisor's %016llx): HOLD",
                    mismatch.c_str(), static_cast<unsigned long long>(digests_.at(mismatch)),
                    static_cast<unsigned long long>(startup_.config_digest));
      Log(text, hfv::service::LogLevel::kError);
    }
    mismatch_service_ = mismatch;
  }
  std::string why;
  const std::string missing = services_->Missing(now, &why);
  if (missing != missing_service_) {
    Log(missing.empty() ? "hfv-" + missing_service_ + " is back (heartbeat)" : "hfv-" + missing + ": " + why + ": HOLD",
        missing.empty() ? hfv::service::LogLevel::kInfo : hfv::service::LogLevel::kWarn);
    missing_service_ = missing;
  }
  return !missing.empty();
}

bool Supervisor::AwaitMatches() {
  const auto start = std::chrono::steady_clock::now();
  auto last_print = start;
  for (;;) {
    std::string missing;
    if (clock_->counters().matched.load() < 1) missing += " hfv/clock writer (hfv-sim);";
    if (status_->counters().matched.load() < 1) missing += " hfv/control_status writer (hfv-controller);";
    if (directive_->counters().matched.load() < 1) missing += " hfv/directive reader (hfv-controller);";
    if (missing.empty()) return true;
    const auto now = std::chrono::steady_clock::now();
    if (now - start > std::chrono::duration<double>(options_.startup_timeout_s)) {
      Log("start-up timed out after " + std::to_string(options_.startup_timeout_s) + " s waiting for:" + missing,
          hfv::service::LogLevel::kError);
      return false;
    }
    if (now - last_print > 5s || last_print == start) {
      Log("STARTING, waiting for:" + missing);
      last_print = now;
    }
    PublishHeartbeat(0, MonotonicNs(), false);
    if (hfv::service::SleepUnlessStopped(20ms)) return false;
  }
}

void Supervisor::OnClockSilent(std::chrono::steady_clock::duration wall_timeout) {
  if (out_.phase == sup::Phase::kDone || out_.phase == sup::Phase::kFault) return;
  const auto silent = std::chrono::steady_clock::now() - last_clock_wall_;
  const bool sim_missing = PollServices() && missing_service_ == "sim";
  if (!clock_lost_ && (sim_missing || silent > wall_timeout)) {
    clock_lost_ = true;
    Log("no hfv/clock since tick " + std::to_string(last_clock_tick_) + " for " +
        std::to_string(std::chrono::duration<double>(silent).count()) + " s of wall time" +
        (sim_missing ? " (hfv-sim's heartbeat missing)" : "") + ": HOLD");
    sup::StepInput in;
    in.sim_time_ns = last_sim_time_ns_;
    in.inputs_healthy = false;
    in.unhealthy_reason = msg::HOLD_SERVICE_MISSING;
    StepAndPublish(last_clock_tick_, last_sim_time_ns_, in, false);
  }
  const double fault_s = startup_.config.task().hold_fault_s();
  if (clock_lost_ && silent > std::chrono::duration<double>(fault_s)) {
    sequencer_->Fault("no hfv/clock for " + std::to_string(fault_s) +
                          " s of wall time (task.hold_fault_s): the simulator is gone",
                      last_sim_time_ns_, &out_);
    PublishTask(last_clock_tick_, last_sim_time_ns_, last_sim_time_ns_);
  }
}

void Supervisor::StepAndPublish(uint64_t tick, int64_t stamp_ns, const sup::StepInput& given, bool publish_to_loop) {
  sup::StepInput in = given;
  if (publish_to_loop) TakeOperatorRequest(&in);
  sequencer_->Step(in, &out_);
  ++ticks_;
  if (publish_to_loop) {
    hfv::dds::Stamp(directive_msg_, tick, stamp_ns);
    directive_msg_.mode(static_cast<uint32_t>(out_.mode));
    directive_msg_.target_spot(out_.target_spot);
    directive_msg_.jaw_rad(out_.jaw_rad);
    directive_->Write(directive_msg_);

    hfv::dds::Stamp(colours_msg_, tick, stamp_ns);
    colours_msg_.spot_count(static_cast<uint32_t>(out_.spot_count));
    for (int i = 0; i < sup::kMaxSpots; ++i) colours_msg_.spots()[i] = static_cast<uint32_t>(out_.colours[i]);
    colours_->Write(colours_msg_);
  }
  PublishTask(tick, stamp_ns, in.sim_time_ns);
}

void Supervisor::PublishTask(uint64_t tick, int64_t stamp_ns, int64_t sim_time_ns) {
  for (const auto& r : sequencer_->LastRecords()) {
    std::ostringstream s;
    s << "t=" << std::fixed << std::setprecision(3) << r.sim_time_ns() * 1e-9 << " s tick " << tick << " journal #"
      << r.seq() << " " << r.ShortDebugString();
    Log(s.str());
  }
  msg::TaskState next = task_msg_;
  next.phase(static_cast<uint32_t>(out_.phase));
  next.current_spot(out_.current_spot);
  next.spot_count(static_cast<uint32_t>(out_.spot_count));
  for (int i = 0; i < sup::kMaxSpots; ++i) {
    next.spots()[i] = static_cast<uint32_t>(out_.colours[i]);
    next.attempts()[i] = out_.attempts[i];
  }
  next.done_count(static_cast<uint32_t>(out_.done_count));
  next.failed_count(static_cast<uint32_t>(out_.failed_count));
  const bool changed = !task_published_ || next.phase() != task_msg_.phase() ||
                       next.current_spot() != task_msg_.current_spot() || next.spots() != task_msg_.spots() ||
                       next.attempts() != task_msg_.attempts() || next.done_count() != task_msg_.done_count() ||
                       next.failed_count() != task_msg_.failed_count();
  if (changed) {
    task_msg_ = next;
    hfv::dds::Stamp(task_msg_, tick, stamp_ns);
    task_state_->Write(task_msg_);
    operating_state_->Write(task_msg_);
    task_published_ = true;
  }
  if (out_.phase != last_phase_) {
    std::ostringstream s;
    s << "t=" << std::fixed << std::setprecision(3) << sim_time_ns * 1e-9 << " s tick " << tick << " phase "
      << hfv::enums::TaskPhaseName(last_phase_) << " -> " << hfv::enums::TaskPhaseName(out_.phase) << " (spot "
      << out_.current_spot << ", " << out_.done_count << " done, " << out_.failed_count << " failed)";
    if (out_.phase == sup::Phase::kFault) s << ": " << sequencer_->machine().fault_reason();
    if (out_.phase == sup::Phase::kHold) s << ": " << hfv::enums::HoldReasonName(out_.hold_reason);
    Log(s.str(), out_.phase == sup::Phase::kFault  ? hfv::service::LogLevel::kError
                 : out_.phase == sup::Phase::kHold ? hfv::service::LogLevel::kWarn
                                                   : hfv::service::LogLevel::kInfo);
    last_phase_ = out_.phase;
  }
  const uint32_t state = out_.phase == sup::Phase::kFault  ? msg::SERVICE_FAULT
                         : out_.phase == sup::Phase::kHold ? msg::SERVICE_HOLD
                                                           : msg::SERVICE_ACTIVE;
  const bool state_changed = state != service_state_;
  service_state_ = state;
  PublishHeartbeat(tick, stamp_ns, state_changed);
}

int Supervisor::RunLockstep() {
  if (!AwaitMatches()) return hfv::service::StopRequested() ? 0 : 1;
  service_state_ = msg::SERVICE_ACTIVE;
  Log("ACTIVE (lockstep): every endpoint matched");
  PublishHeartbeat(0, MonotonicNs(), true);
  const auto wall_timeout =
      std::chrono::milliseconds(static_cast<int64_t>(startup_.config.sim().lockstep_wall_timeout_s() * 1000));
  // One tick period of wall time: how long the sim itself waits per tick once it has timed out.
  const auto tick_period = std::chrono::milliseconds(std::max<int64_t>(
      1, std::llround(startup_.config.sim().steps_per_tick() * startup_.config.sim().physics_step_s() * 1000)));
  bool first = true;
  // After a missing status the sim advances at wall pace (one tick per tick period, docs/METHOD.md §Tick). Waiting
  // the full wall timeout for every tick would leave the supervisor further behind the clock with each tick, and a
  // restarted controller waiting for a directive of the current tick would never get one: so, once behind, run
  // on the newest clock tick and wait one tick period, like the sim, until a status of the right tick arrives.
  bool behind = false;
  while (!hfv::service::StopRequested()) {
    msg::Clock clock;
    if (!clock_->PopWait(clock, 100ms)) {
      if (clock_seen_) OnClockSilent(wall_timeout);
      PublishHeartbeat(ticks_, MonotonicNs(), false);
      continue;
    }
    if (behind) {
      msg::Clock newer;
      while (clock_->Pop(newer)) clock = newer;
    }
    const uint64_t n = clock.header().tick();
    if (clock_lost_) {
      Log("hfv/clock is back at tick " + std::to_string(n));
      clock_lost_ = false;
    }
    if (clock_seen_ && n < last_clock_tick_) {
      // A restarted sim starts a new world at tick 0: the arm and the skin the task was working on are gone.
      sequencer_->Fault("hfv-sim restarted: its clock went back from tick " + std::to_string(last_clock_tick_) +
                            " to tick " + std::to_string(n) + " (a new simulated world)",
                        last_sim_time_ns_, &out_);
      first = true;  // the new clock's status n - 1 is not ours to wait for
    }
    clock_seen_ = true;
    last_clock_tick_ = n;
    last_sim_time_ns_ = clock.sim_time_ns();
    hfv::service::SetLogSimTime(last_sim_time_ns_);
    last_clock_wall_ = std::chrono::steady_clock::now();
    sup::StepInput in;
    in.sim_time_ns = clock.sim_time_ns();
    // Tick 0, and the first tick after a (re)start, use the initial state: status(n-1) may predate our reader.
    if (!first && n > 0) {
      msg::ControlStatus st;
      // Wait in slices, and stop waiting once a critical service is missing: its status may never come (a dead
      // controller, or a controller waiting for a dead camera or force), so hold now rather than after the timeout.
      const auto deadline = std::chrono::steady_clock::now() + (behind ? tick_period : wall_timeout);
      bool got = false;
      while (!got && !hfv::service::StopRequested()) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline -
                                                                                std::chrono::steady_clock::now());
        if (left.count() <= 0) break;
        got = status_->PopUntil(st, [&](const msg::ControlStatus& m) { return m.header().tick() >= n - 1; },
                                std::min(left, std::chrono::milliseconds(100)));
        if (!got && PollServices()) break;
      }
      if (got && st.header().tick() == n - 1) {
        in.status = ToSample(st);
        if (behind) Log("control status of tick " + std::to_string(n - 1) + " arrived: back in step");
        behind = false;
      } else {
        ++status_timeouts_;
        if (!got && !behind) {
          Log("no control status for tick " + std::to_string(n - 1) +
              (missing_service_.empty() ? " within the wall timeout" : " (hfv-" + missing_service_ + " missing)") +
              ": HOLD");
        }
        behind = true;
      }
    }
    first = false;
    CheckServices(&in);
    StepAndPublish(n, clock.sim_time_ns(), in);
  }
  return 0;
}

int Supervisor::RunRealtime() {
  service_state_ = msg::SERVICE_ACTIVE;
  Log("ACTIVE (realtime)");
  const double period_s = startup_.config.sim().steps_per_tick() * startup_.config.sim().physics_step_s();
  const auto period = std::chrono::nanoseconds(static_cast<int64_t>(period_s * 1e9));
  const auto stale_after = 3 * period;
  auto next = std::chrono::steady_clock::now();
  while (!hfv::service::StopRequested()) {
    next += period;
    std::this_thread::sleep_until(next);
    const auto now = std::chrono::steady_clock::now();
    if (now - next > 5 * period) next = now;  // after a stall, slip rather than burst
    sup::StepInput in;
    in.sim_time_ns = MonotonicNs();
    msg::ControlStatus st;
    hfv::dds::ReceiveInfo info;
    const bool have_status = status_->Latest(st, &info);
    status_seen_ = status_seen_ || have_status;
    if (have_status && now - info.received <= stale_after) {
      in.status = ToSample(st);
    } else if (status_seen_) {
      // Counted once the controller's status stream has started: the supervisor goes ACTIVE before the
      // controller's first status, and those first periods are not a late status (they were the 1-2
      // "deadline misses" of every realtime bench run). Before it, the step has no status, as before.
      ++status_timeouts_;
    }
    msg::FilteredWrench w;
    hfv::dds::ReceiveInfo winfo;
    if (wrench_->Latest(w, &winfo)) {
      if (now - winfo.received > stale_after) {
        in.inputs_healthy = false;
        in.unhealthy_reason = msg::HOLD_STALE_INPUT;
      } else if (!w.healthy()) {
        in.inputs_healthy = false;
        in.unhealthy_reason = msg::HOLD_FORCE_UNHEALTHY;
      }
    }
    msg::Clock clock;
    const bool have_clock = clock_->Latest(clock);
    const uint64_t tick = have_clock ? clock.header().tick() : ticks_;
    if (have_clock) hfv::service::SetLogSimTime(clock.sim_time_ns());
    CheckServices(&in);
    StepAndPublish(tick, in.sim_time_ns, in);
  }
  return 0;
}

int Supervisor::Run() {
  const int rc = startup_.clock_mode == "realtime" ? RunRealtime() : RunLockstep();
  service_state_ = msg::SERVICE_STOPPING;
  PublishHeartbeat(ticks_, MonotonicNs(), true);
  clock_->Interrupt();
  status_->Interrupt();
  Log("stopped after " + std::to_string(ticks_) + " ticks, " + std::to_string(sequencer_->records_written()) +
      " journal records written");
  return rc;
}

}  // namespace hfv::supervisor_service
