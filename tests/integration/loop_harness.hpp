// The running closed loop as a process test sees it: a merged config, the service processes (or whatever
// started them), and the test's own recording of the run from its own DDS participant. Shared by the fault,
// rig and multi-host tests (docs/METHOD.md §Tests: every figure is computed from the test's recording).
//
// The recording keeps per tick: ground truth (sim time, peak true force, tip), the sim's status (hold and its
// cause), the task state, control and ik statuses, the joint command and joint state, force health; and the
// supervisor's heartbeats in arrival order; with a moving endoscope (ecm_view.enabled) also ECM/measured_js and
// ECM/servo_jp. The test's participant publishes a heartbeat (service name `LoopOptions::heartbeat_name`) that the
// sim's start gate awaits, so tick 0 comes only once it is matched.
#pragma once

#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "config/system_config.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "journal/journal.hpp"
#include "service/heartbeat.hpp"

namespace hfv::testing {

using SteadyClock = std::chrono::steady_clock;

inline double Seconds(SteadyClock::duration d) { return std::chrono::duration<double>(d).count(); }

/// The six services of the closed loop, in start order (hfv-ecm joins them when the config enables the view law:
/// Loop::Services()).
inline const std::vector<std::string>& LoopServices() {
  static const std::vector<std::string> s{"sim", "camera", "force", "controller", "ik", "supervisor"};
  return s;
}

struct LoopOptions {
  std::string test;     ///< the test's name: run folders are /tmp/hfv_<test>_<pid>_<name>
  std::string name;     ///< this scenario's name
  std::string overlay;  ///< partial config merged over configs/default.pbtxt
  std::string bin;      ///< the build's services/ directory
  int domain = 0;
  std::string rig;             ///< "" or the rig id of every service and of the test's participant
  /// The test's heartbeat, awaited by the sim ("": `test`). Loops alive at the same time in one rig need
  /// different names: the sim of one would take the other's ACTIVE heartbeat for its own observer's.
  std::string heartbeat_name;
  /// Placement of the test's participant (multi-host tests): see dds::ParticipantOptions.
  std::string host_address, discovery_server;
  std::vector<std::string> peers;
  /// The test's participant is made by Connect() (e.g. once the services run), not by the constructor.
  bool connect_later = false;
  /// DDS Security: a deploy/pki folder for every service (--security) and the test's participant (identity
  /// hfv-test); "": off for all.
  std::string security_dir;
  std::string clock = "lockstep";  ///< the clock mode of every service and of the test's participant
  /// Runs the judge too: hfv-evaluate, started first and awaited by the sim, writes summary.json into dir() when
  /// the task ends (StopAll waits for it; JudgeExit() is its exit code).
  bool judge = false;
};

struct TruthRow {
  double sim_s = 0.0, peak_force_n = 0.0, min_force_n = 0.0;
  double tip[3] = {};
};
struct JsRow {
  SteadyClock::time_point wall;  // when it was received (a restarted sim reuses tick numbers)
  double max_speed = 0.0;
  double q[6] = {};
};
struct SimStatusRow {
  SteadyClock::time_point wall;
  bool holding = false;
  uint32_t cause = 0;
  double hold_started_s = -1.0;
  uint64_t lockstep_timeouts = 0;
  uint64_t force_limited = 0;  // commands the sim's force guard cut back, so far
  uint64_t rejected_foreign = 0, rejected_step = 0;  // refused: a second commander's, a too large step
  std::string foreign_commander;  // the refused writer the sim names ("" if none)
};
struct StatusRow {
  SteadyClock::time_point wall;
  bool holding = false;
  uint32_t reason = 0;
};
struct CommandRow {
  SteadyClock::time_point wall;
  double q[6] = {};
};
struct FeaturesRow {
  bool valid = false;
  uint32_t points_found = 0;
};
struct SupervisorBeat {
  SteadyClock::time_point wall;
  uint32_t state = 0, hold_reason = 0;
};

class Loop {
 public:
  explicit Loop(const LoopOptions& o) : o_(o) {
    if (o_.heartbeat_name.empty()) o_.heartbeat_name = o_.test;
    EXPECT_LT(o_.heartbeat_name.size(), msg::Heartbeat().service().size()) << "heartbeat name too long";
    dir_ = FreshDir("/tmp/hfv_" + o_.test + "_" + std::to_string(getpid()) + "_" + o_.name);
    config_ = dir_ + "/config.pbtxt";
    const std::string overlay_path = dir_ + "/overlay.pbtxt";
    std::ofstream(overlay_path) << o_.overlay;
    ChildProcess merge({o_.bin + "/config_tool/hfv-config", "merge", "--base", "configs/default.pbtxt",
                        "--overlay", overlay_path, "--out", config_},
                       dir_ + "/merge.log");
    EXPECT_EQ(merge.Wait(std::chrono::seconds(20)), 0) << ReadFile(dir_ + "/merge.log");
    system_ = config::LoadSystemConfig(config_);
    services_ = LoopServices();
    if (system_.ecm_view().enabled()) services_.push_back("ecm");
    tick_s_ = system_.sim().steps_per_tick() * system_.sim().physics_step_s();
    if (!o_.connect_later) Connect();
  }

  /// Makes the test's participant, its heartbeat and its readers.
  void Connect() {
    dds::ParticipantOptions po;
    po.domain_id = o_.domain;
    po.clock_mode = o_.clock;
    po.name = "hfv-" + o_.heartbeat_name;
    po.rig = o_.rig;
    po.host_address = o_.host_address;
    po.discovery_server = o_.discovery_server;
    po.peers = o_.peers;
    po.security_dir = o_.security_dir;
    po.identity = "hfv-test";
    p_ = std::make_unique<dds::Participant>(po);
    auto& p = *p_;
    using dds::QosClass;
    namespace topics = dds::topics;
    heartbeat_ = std::make_unique<service::HeartbeatPublisher>(p, o_.heartbeat_name);
    truth_ = std::make_unique<dds::Reader<msg::GroundTruthPubSubType>>(p, topics::kGroundTruth, 1 << 16);
    sim_status_ = std::make_unique<dds::Reader<msg::SimStatusPubSubType>>(p, topics::kSimStatus, 1 << 16);
    task_ = std::make_unique<dds::Reader<msg::TaskStatePubSubType>>(p, topics::kTaskState, 1 << 12);
    control_ = std::make_unique<dds::Reader<msg::ControlStatusPubSubType>>(p, topics::kControlStatus, 1 << 16);
    ik_ = std::make_unique<dds::Reader<msg::IkStatusPubSubType>>(p, topics::kIkStatus,
                                                                1 << 16);
    command_ = std::make_unique<dds::Reader<msg::JointCommandPubSubType>>(p, topics::kServoJp, 1 << 16);
    js_ = std::make_unique<dds::Reader<msg::JointStatePubSubType>>(p, topics::kMeasuredJs, 1 << 16);
    beats_ = std::make_unique<dds::Reader<msg::HeartbeatPubSubType>>(p, topics::kHeartbeat, 1 << 16);
    wrench_ = std::make_unique<dds::Reader<msg::FilteredWrenchPubSubType>>(p, topics::kMeasuredCf, 1 << 16);
    features_ = std::make_unique<dds::Reader<msg::FeaturesPubSubType>>(p, topics::kFeatures, 1 << 16);
    if (system_.ecm_view().enabled()) {
      ecm_js_ = std::make_unique<dds::Reader<msg::JointStatePubSubType>>(p, topics::kEcmMeasuredJs, 1 << 16);
      ecm_command_ = std::make_unique<dds::Reader<msg::JointCommandPubSubType>>(p, topics::kEcmServoJp, 1 << 16);
    }
  }

  ~Loop() {
    for (auto& [name, proc] : procs_) proc->Kill();
    if (judge_) judge_->Kill();
  }

  const config::System& system() const { return system_; }
  const std::string& dir() const { return dir_; }
  const std::string& config_path() const { return config_; }
  const LoopOptions& options() const { return o_; }
  double tick_s() const { return tick_s_; }
  /// The services of this loop in start order: the six, plus "ecm" when the config enables the view law.
  const std::vector<std::string>& Services() const { return services_; }
  /// hfv-evaluate's exit code once StopAll has waited for it (LoopOptions::judge); -1 before or without it.
  int JudgeExit() const { return judge_exit_; }

  /// A service's command line: the clock mode, the test's domain and rig; the sim awaits the five others and the
  /// test (lockstep).
  std::vector<std::string> Args(const std::string& service) const {
    std::vector<std::string> a{o_.bin + "/" + service + "/hfv-" + service, "--config", config_, "--domain",
                               std::to_string(o_.domain), "--clock", o_.clock, "--security",
                               o_.security_dir.empty() ? "off" : o_.security_dir};
    if (!o_.rig.empty()) a.insert(a.end(), {"--rig", o_.rig});
    if (service == "sim") {
      std::string await;
      for (const auto& s : services_) await += s == "sim" ? "" : s + ",";
      if (o_.judge) await += "evaluate,";
      a.insert(a.end(), {"--await", await + o_.heartbeat_name});
    }
    if (service == "supervisor") a.insert(a.end(), {"--journal", dir_ + "/journal"});
    auto extra = extra_args.find(service);
    if (extra != extra_args.end()) a.insert(a.end(), extra->second.begin(), extra->second.end());
    return a;
  }

  void StartAll() {
    if (o_.judge && !judge_) {
      std::vector<std::string> a = Args("evaluate");
      a.insert(a.end(), {"--out", dir_, "--scenario", o_.name, "--max-sim-time", "600"});
      judge_ = std::make_unique<ChildProcess>(a, dir_ + "/evaluate.log");
    }
    for (const auto& s : services_) Start(s);
  }
  void Start(const std::string& service) {
    procs_[service] = std::make_unique<ChildProcess>(Args(service), dir_ + "/" + service + ".log");
    expected_down_.erase(service);
  }
  ChildProcess& Proc(const std::string& service) { return *procs_.at(service); }

  /// SIGKILL to the service's process group; waits until it is reaped.
  void Kill9(const std::string& service) {
    expected_down_.insert(service);
    Proc(service).Signal(SIGKILL);
    EXPECT_EQ(Proc(service).Wait(std::chrono::seconds(5)), 128 + SIGKILL) << o_.name << ": " << service;
  }

  /// Drains every reader into the recording and publishes the test's heartbeat (the sim's start gate).
  void Poll() {
    const bool matched = truth_->counters().matched >= 1 && sim_status_->counters().matched >= 1 &&
                         task_->counters().matched >= 1 && control_->counters().matched >= 1 &&
                         ik_->counters().matched >= 1 && command_->counters().matched >= 1 &&
                         js_->counters().matched >= 1 && features_->counters().matched >= 1;
    heartbeat_->Publish(0, 0, matched ? msg::SERVICE_ACTIVE : msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
    const auto now = SteadyClock::now();
    msg::GroundTruth g;
    while (truth_->Pop(g)) {
      TruthRow& r = truth[g.header().tick()];
      r.sim_s = g.header().stamp_ns() * 1e-9;
      r.peak_force_n = g.peak_normal_force_n();
      r.min_force_n = g.min_normal_force_n();
      for (int i = 0; i < 3; ++i) r.tip[i] = g.X_WT_position_m()[i];
      last_tick = std::max(last_tick, g.header().tick());
    }
    msg::SimStatus s;
    while (sim_status_->Pop(s)) {
      SimStatusRow& r = sim_status[s.header().tick()];
      r.wall = now;
      r.holding = s.holding();
      r.cause = s.hold_cause();
      r.hold_started_s = s.hold_started_ns() * 1e-9;
      r.lockstep_timeouts = s.lockstep_timeouts();
      r.force_limited = s.commands_force_limited();
      r.rejected_foreign = s.commands_rejected_foreign();
      r.rejected_step = s.commands_rejected_step();
      r.foreign_commander.assign(s.foreign_commander().data(),
                                 strnlen(s.foreign_commander().data(), s.foreign_commander().size()));
    }
    msg::TaskState t;
    while (task_->Pop(t)) task[t.header().tick()] = t;
    msg::ControlStatus c;
    while (control_->Pop(c)) control[c.header().tick()] = {now, c.holding(), c.hold_reason()};
    msg::IkStatus k;
    while (ik_->Pop(k)) ik[k.header().tick()] = {now, k.holding(), k.hold_reason()};
    msg::JointCommand cmd;
    while (command_->Pop(cmd)) {
      CommandRow& r = commands[cmd.header().tick()];
      r.wall = now;
      for (int i = 0; i < 6; ++i) r.q[i] = cmd.position()[i];
    }
    msg::FilteredWrench w;
    while (wrench_->Pop(w)) force_health[w.header().tick()] = w.health_flags();
    msg::Features f;
    while (features_->Pop(f)) features[f.header().tick()] = {f.valid(), f.points_found()};
    msg::Heartbeat hb;
    while (beats_->Pop(hb)) {
      const std::string service = service::ServiceName(hb);
      if (service == "supervisor") supervisor.push_back({now, hb.state(), hb.hold_reason()});
      bad_samples[service] = std::max(bad_samples[service], hb.bad_samples());
    }
    if (ecm_js_) {
      msg::JointState e;
      while (ecm_js_->Pop(e)) Fill(e, 4, now, &ecm_joints[e.header().tick()]);
      msg::JointCommand ec;
      while (ecm_command_->Pop(ec)) {
        CommandRow& r = ecm_commands[ec.header().tick()];
        r.wall = now;
        for (int i = 0; i < 4; ++i) r.q[i] = ec.position()[i];
      }
    }
    msg::JointState js;
    while (js_->Pop(js)) Fill(js, 6, now, &joints[js.header().tick()]);
  }

  /// Polls every 20 ms until `done()` or `timeout`; fails (false) if a service that should run has exited.
  bool WaitUntil(const std::function<bool()>& done, std::chrono::seconds timeout, const std::string& what) {
    const auto until = SteadyClock::now() + timeout;
    while (SteadyClock::now() < until) {
      Poll();
      if (done()) return true;
      for (auto& [service, proc] : procs_) {
        if (!expected_down_.count(service) && proc->Wait(std::chrono::milliseconds(0)) >= 0) {
          // Its log's end goes into the failure: the folder is made anew by the next run of the case.
          const std::string log = ReadFile(dir_ + "/" + service + ".log");
          ADD_FAILURE() << o_.name << ": hfv-" << service << " exited (" << proc->Wait(std::chrono::milliseconds(0))
                        << ") while waiting for " << what << "; logs in " << dir_ << "; the end of " << service
                        << ".log:\n"
                        << (log.size() > 4000 ? log.substr(log.size() - 4000) : log);
          return false;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << o_.name << ": timed out after " << timeout.count() << " s waiting for " << what
                  << "; logs in " << dir_ << "; the test's readers matched: ground truth "
                  << truth_->counters().matched << ", sim status " << sim_status_->counters().matched << ", task "
                  << task_->counters().matched << ", control " << control_->counters().matched << ", ik "
                  << ik_->counters().matched << ", command " << command_->counters().matched << ", joints "
                  << js_->counters().matched;
    return false;
  }

  /// SIGTERM to every service this object started and that still runs; each must exit 0. The judge, if any, is
  /// first given 60 s to end by itself (it does once it has judged every tick up to the task's end).
  void StopAll() {
    Poll();
    if (judge_ && judge_exit_ < 0) {
      judge_exit_ = TaskEnded() ? judge_->Wait(std::chrono::seconds(60)) : -1;
      if (judge_exit_ < 0) judge_exit_ = judge_->Kill();
    }
    for (const auto& s : services_) {
      auto it = procs_.find(s);
      if (it == procs_.end() || !it->second->running()) continue;
      EXPECT_EQ(it->second->Kill(), 0) << o_.name << ": hfv-" << s << " did not stop cleanly; logs in " << dir_;
    }
  }

  const msg::TaskState* LatestTask() const { return task.empty() ? nullptr : &task.rbegin()->second; }
  bool TaskEnded() const {
    const msg::TaskState* t = LatestTask();
    return t != nullptr && (t->phase() == msg::PHASE_DONE || t->phase() == msg::PHASE_FAULT);
  }
  double PeakForce() const {
    double peak = 0.0;
    for (const auto& [tick, r] : truth) peak = std::max(peak, r.peak_force_n);
    return peak;
  }
  /// Commands the sim's force guard cut back over the run (its count in the last recorded hfv/sim_status).
  uint64_t ForceLimited() const { return sim_status.empty() ? 0 : sim_status.rbegin()->second.force_limited; }

  std::map<uint64_t, TruthRow> truth;
  std::map<uint64_t, SimStatusRow> sim_status;
  std::map<uint64_t, msg::TaskState> task;
  std::map<uint64_t, StatusRow> control, ik;
  std::map<uint64_t, CommandRow> commands;
  std::map<uint64_t, JsRow> joints;
  std::vector<SupervisorBeat> supervisor;        // hfv-supervisor's heartbeats, in arrival order
  std::map<uint64_t, uint32_t> force_health;     // PSM1/body/measured_cf health flags per tick
  std::map<uint64_t, FeaturesRow> features;      // hfv/features per tick
  std::map<uint64_t, JsRow> ecm_joints;          // ECM/measured_js per tick (q[0..3]; ecm_view enabled only)
  std::map<uint64_t, CommandRow> ecm_commands;   // ECM/servo_jp per tick, as received (ecm_view enabled only)
  std::map<std::string, std::vector<std::string>> extra_args;  // per service, appended to its command line
  std::map<std::string, uint64_t> bad_samples;   // per service: the largest bad-sample count its heartbeat reported
  uint64_t last_tick = 0;

 private:
  /// A joint state's first `n` joints into a row.
  static void Fill(const msg::JointState& js, int n, SteadyClock::time_point wall, JsRow* r) {
    r->wall = wall;
    r->max_speed = 0.0;
    for (int i = 0; i < n; ++i) {
      r->max_speed = std::max(r->max_speed, std::abs(js.velocity()[i]));
      r->q[i] = js.position()[i];
    }
  }

  LoopOptions o_;
  std::string dir_, config_;
  config::System system_;
  double tick_s_ = 0.033;
  std::vector<std::string> services_;
  std::unique_ptr<ChildProcess> judge_;
  int judge_exit_ = -1;
  std::unique_ptr<dds::Participant> p_;
  std::unique_ptr<service::HeartbeatPublisher> heartbeat_;
  std::unique_ptr<dds::Reader<msg::GroundTruthPubSubType>> truth_;
  std::unique_ptr<dds::Reader<msg::SimStatusPubSubType>> sim_status_;
  std::unique_ptr<dds::Reader<msg::TaskStatePubSubType>> task_;
  std::unique_ptr<dds::Reader<msg::ControlStatusPubSubType>> control_;
  std::unique_ptr<dds::Reader<msg::IkStatusPubSubType>> ik_;
  std::unique_ptr<dds::Reader<msg::JointCommandPubSubType>> command_;
  std::unique_ptr<dds::Reader<msg::JointStatePubSubType>> js_;
  std::unique_ptr<dds::Reader<msg::HeartbeatPubSubType>> beats_;
  std::unique_ptr<dds::Reader<msg::FilteredWrenchPubSubType>> wrench_;
  std::unique_ptr<dds::Reader<msg::FeaturesPubSubType>> features_;
  std::unique_ptr<dds::Reader<msg::JointStatePubSubType>> ecm_js_;
  std::unique_ptr<dds::Reader<msg::JointCommandPubSubType>> ecm_command_;
  std::map<std::string, std::unique_ptr<ChildProcess>> procs_;
  std::set<std::string> expected_down_;
};

/// The journal's stitching / stitched records per spot.
struct JournalCounts {
  std::map<uint32_t, int> stitching, stitched;
  std::map<int, int> aborts;  ///< spot_aborted records by journal::AbortReason
  int resumed = 0;
  bool done = false;
  /// "REASON xN, ..." over `aborts`, "none" when there are none.
  std::string AbortText() const {
    std::string text;
    for (const auto& [reason, count] : aborts) {
      text += std::string(text.empty() ? "" : ", ") + journal::AbortReason_Name(reason) + " x" + std::to_string(count);
    }
    return text.empty() ? "none" : text;
  }
};
inline JournalCounts CountJournal(const std::string& journal_dir) {
  JournalCounts c;
  const auto j = journal::ReadJournal(journal_dir + "/journal.hfvj");
  for (const auto& r : j.records) {
    if (r.has_stitching()) c.stitching[r.stitching().spot()]++;
    if (r.has_stitched()) c.stitched[r.stitched().spot()]++;
    if (r.has_resumed()) c.resumed++;
    if (r.has_spot_aborted()) c.aborts[r.spot_aborted().reason()]++;
    if (r.has_run_done()) c.done = true;
  }
  return c;
}

/// Every visited spot completed exactly once, none skipped, none failed: from the recorded task states and the
/// supervisor's journal in `journal_dir`.
inline void ExpectCompletedOnce(const std::string& name, const Loop& loop, const std::string& journal_dir) {
  const msg::TaskState* t = loop.LatestTask();
  ASSERT_NE(t, nullptr) << name;
  EXPECT_EQ(t->phase(), msg::PHASE_DONE) << name;
  uint32_t visit = loop.system().task().spots_to_visit();
  if (visit == 0) visit = t->spot_count();  // 0: all the scene's spots
  EXPECT_EQ(t->done_count(), visit) << name;
  EXPECT_EQ(t->failed_count(), 0u) << name;
  for (uint32_t i = 0; i < visit; ++i) EXPECT_EQ(t->spots()[i], msg::SPOT_DONE) << name << " spot " << i;
  // A spot never goes back from DONE in the recorded task states.
  std::map<uint32_t, bool> seen_done;
  for (const auto& [tick, s] : loop.task) {
    for (uint32_t i = 0; i < visit; ++i) {
      if (seen_done[i]) {
        EXPECT_EQ(s.spots()[i], msg::SPOT_DONE) << name << ": spot " << i << " left DONE at " << tick;
      }
      if (s.spots()[i] == msg::SPOT_DONE) seen_done[i] = true;
    }
  }
  const JournalCounts j = CountJournal(journal_dir);
  EXPECT_TRUE(j.done) << name << ": no run_done in the journal";
  for (uint32_t i = 0; i < visit; ++i) {
    EXPECT_EQ(j.stitched.count(i) ? j.stitched.at(i) : 0, 1) << name << ": spot " << i << " stitched";
    EXPECT_EQ(j.stitching.count(i) ? j.stitching.at(i) : 0, 1) << name << ": spot " << i << " stitching";
  }
}

}  // namespace hfv::testing
