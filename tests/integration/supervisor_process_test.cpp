// hfv-supervisor as a real process (label integration, inside `unshare -n` via netns_run.sh): this test plays
// the sim (hfv/clock, one tick at a time) and the controller (hfv/control_status from a synthetic model of the
// directive), checks the lockstep contract (directive(n) and colours(n) carry tick n), kills the supervisor
// with SIGKILL between "stitching" and "stitched" and again during SERVO, restarts it on the same journal, and
// checks that it resumes through a hold, never cycles the jaw twice on a spot, and finishes every spot.
//
// Usage: supervisor_process_test --domain N --supervisor PATH [gtest flags]
#include <gtest/gtest.h>
#include <google/protobuf/text_format.h>
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "config/system_config.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "journal/journal.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = hfv::msg;
namespace fs = std::filesystem;
namespace topics = hfv::dds::topics;

int g_domain = 60;
std::string g_supervisor;
constexpr int64_t kTickNs = 33'000'000;

// A started process in its own process group, killed (group) when it goes out of scope.
class Process {
 public:
  Process(const std::vector<std::string>& args, const std::string& log) {
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
      }
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    setpgid(pid_, pid_);
  }
  ~Process() {
    if (pid_ <= 0) return;
    kill(-pid_, SIGKILL);
    int status = 0;
    waitpid(pid_, &status, 0);
  }
  pid_t pid() const { return pid_; }
  /// Sends `sig` to the group (0: none) and waits up to `timeout` for the exit; returns the wait status or -1.
  int Signal(int sig, std::chrono::milliseconds timeout) {
    kill(-pid_, sig);
    const auto until = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < until) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return status;
      }
      std::this_thread::sleep_for(10ms);
    }
    return -1;
  }

 private:
  pid_t pid_ = -1;
};

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// The controller stand-in: the status of tick n answers directive(n).
struct FakeController {
  uint32_t mode = msg::MODE_HOLD;
  int32_t spot = -1;
  int ticks = 0;
  bool contact = false;
  double force = 0;
  double servo_error = 5;

  void Respond(const msg::Directive& d, msg::ControlStatus& s) {
    if (d.mode() != mode || d.target_spot() != spot) {
      mode = d.mode();
      spot = d.target_spot();
      ticks = 0;
    } else {
      ++ticks;
    }
    bool converged = false;
    if (mode == msg::MODE_HOME) {
      contact = false;
      force = 0;
      servo_error = 5;
      converged = ticks >= 6;
    } else if (mode == msg::MODE_RETRACT) {
      contact = false;
      force = 0;
      converged = ticks >= 3;
    } else if (mode == msg::MODE_SERVO) {
      if (!contact && ticks >= 10) contact = true;
      if (contact) force += 0.3 * (0.5 - force);
      servo_error = std::max(0.05, servo_error * 0.8);
    }
    s.mode(mode);
    s.target_spot(spot);
    s.force_n(force);
    s.force_error_n(0.5 - force);
    s.servo_error_px_rms(servo_error);
    s.in_contact(contact);
    s.converged(converged);
    s.holding(mode == msg::MODE_HOLD);
    s.hold_reason(mode == msg::MODE_HOLD ? msg::HOLD_DIRECTIVE : msg::HOLD_NONE);
  }
};

class SupervisorProcess : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(g_supervisor.empty()) << "pass --supervisor PATH";
    char tmpl[] = "/tmp/hfv_supervisor_process_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    // The default config with a short task: 2 spots, 0.5 s dwell.
    auto system = hfv::config::LoadSystemConfig("configs/default.pbtxt");
    system.mutable_task()->set_spots_to_visit(2);
    system.mutable_task()->set_dwell_s(0.5);
    std::string text;
    ASSERT_TRUE(google::protobuf::TextFormat::PrintToString(system, &text));
    config_ = dir_ + "/config.pbtxt";
    std::ofstream(config_) << text;
    journal_ = dir_ + "/journal";
  }
  void TearDown() override {
    if (HasFailure()) {
      for (int i = 1; i <= runs_; ++i) {
        std::cout << "---- supervisor run " << i << " log ----\n" << ReadText(Log(i));
      }
    }
    fs::remove_all(dir_);
  }
  std::string Log(int run) const { return dir_ + "/supervisor." + std::to_string(run) + ".log"; }
  std::unique_ptr<Process> StartSupervisor(const std::vector<std::string>& extra = {}) {
    ++runs_;
    std::vector<std::string> args{g_supervisor, "--config", config_, "--domain", std::to_string(g_domain), "--clock",
                                  "lockstep", "--journal", journal_, "--startup-timeout-s", "60"};
    args.insert(args.end(), extra.begin(), extra.end());
    return std::make_unique<Process>(args, Log(runs_));
  }

  std::string dir_, config_, journal_;
  int runs_ = 0;
};

// Waits for a heartbeat of service "supervisor" from `pid` in `state`.
bool AwaitHeartbeat(hfv::dds::Reader<msg::HeartbeatPubSubType>& r, pid_t pid, uint32_t state,
                    std::chrono::milliseconds timeout) {
  msg::Heartbeat hb;
  return r.PopUntil(hb,
                    [&](const msg::Heartbeat& h) {
                      return std::string(h.service().data()) == "supervisor" && h.pid() == pid && h.state() == state;
                    },
                    timeout);
}

TEST_F(SupervisorProcess, LockstepTicksAndResumeAfterSigkillNeverStitchTwice) {
  hfv::dds::ParticipantOptions po;
  po.domain_id = g_domain;
  po.name = "hfv-test-sim-controller";
  hfv::dds::Participant p(po);
  const std::string status_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kStatus);
  const std::string command_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kCommand);
  const std::string state_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kState);
  hfv::dds::Reader<msg::HeartbeatPubSubType> heartbeats(p, topics::kHeartbeat, status_qos, 256);

  // Started before the sim and controller endpoints exist: it must report STARTING and wait.
  auto sup = StartSupervisor();
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_STARTING, 30s)) << "no STARTING heartbeat";

  hfv::dds::Writer<msg::ClockPubSubType> clock(p, topics::kClock, status_qos);
  hfv::dds::Writer<msg::ControlStatusPubSubType> status(p, topics::kControlStatus, status_qos);
  hfv::dds::Reader<msg::DirectivePubSubType> directives(p, topics::kDirective, command_qos, 256);
  hfv::dds::Reader<msg::LandmarkColoursPubSubType> colours(p, topics::kLandmarkColours, state_qos, 16);
  hfv::dds::Reader<msg::TaskStatePubSubType> task(p, topics::kTaskState, state_qos, 16);
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_ACTIVE, 30s)) << "no ACTIVE heartbeat";
  ASSERT_TRUE(directives.WaitForMatched(1, 20s));
  ASSERT_TRUE(clock.WaitForMatched(1, 20s));
  ASSERT_TRUE(status.WaitForMatched(1, 20s));

  FakeController ctl;
  uint64_t n = 0;
  std::map<int, std::map<int, int>> jaw_closes;  // run -> spot -> closes
  bool jaw_closed = false;
  msg::TaskState last_task;
  bool have_task = false;
  int run = 1;
  const auto wall_start = std::chrono::steady_clock::now();
  uint64_t ticks_run = 0;

  // One lockstep tick: clock(n) -> directive(n), colours(n) -> status(n).
  auto tick = [&](msg::Directive& d) {
    msg::Clock c;
    hfv::dds::Stamp(c, n, static_cast<int64_t>(n) * kTickNs);
    c.mode(msg::CLOCK_MODE_LOCKSTEP);
    c.sim_time_ns(static_cast<int64_t>(n) * kTickNs);
    c.steps_per_tick(33);
    c.physics_step_s(1e-3);
    EXPECT_TRUE(clock.Write(c));
    const bool got = directives.PopUntil(d, [&](const msg::Directive& m) { return m.header().tick() >= n; }, 15s);
    EXPECT_TRUE(got) << "no directive for tick " << n;
    if (!got) return false;
    EXPECT_EQ(d.header().tick(), n);
    msg::LandmarkColours lc;
    const bool got_colours =
        colours.PopUntil(lc, [&](const msg::LandmarkColours& m) { return m.header().tick() >= n; }, 5s);
    EXPECT_TRUE(got_colours) << "no landmark colours for tick " << n;
    if (got_colours) {
      EXPECT_EQ(lc.header().tick(), n);
      EXPECT_EQ(lc.spot_count(), 2u);
    }
    msg::TaskState ts;
    while (task.Pop(ts)) {
      last_task = ts;
      have_task = true;
    }
    const bool closed = d.jaw_rad() < -0.1;
    if (closed && !jaw_closed) jaw_closes[run][d.target_spot()]++;
    jaw_closed = closed;
    msg::ControlStatus s;
    hfv::dds::Stamp(s, n, static_cast<int64_t>(n) * kTickNs);
    ctl.Respond(d, s);
    EXPECT_TRUE(status.Write(s));
    ++n;
    ++ticks_run;
    return true;
  };

  msg::Directive d;
  // Run 1: until the jaw closes on spot 0 ("stitching 0" is journalled before that directive), then SIGKILL.
  bool killed = false;
  for (int i = 0; i < 3000 && !killed; ++i) {
    ASSERT_TRUE(tick(d));
    if (d.jaw_rad() < -0.1 && d.target_spot() == 0) {
      const int st = sup->Signal(SIGKILL, 5s);
      ASSERT_NE(st, -1);
      EXPECT_TRUE(WIFSIGNALED(st) && WTERMSIG(st) == SIGKILL);
      killed = true;
    }
  }
  ASSERT_TRUE(killed) << "the jaw never closed on spot 0";
  {
    const auto j = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
    ASSERT_FALSE(j.records.empty());
    EXPECT_TRUE(j.records.back().has_stitching()) << j.records.back().ShortDebugString();
  }
  // The real sim keeps advancing sim time in HOLD while a service is missing.
  n += 30;

  // Run 2: restarted on the same journal; the tool is still on the skin (the fake controller held it).
  run = 2;
  sup = StartSupervisor();
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_ACTIVE, 30s)) << "restarted supervisor not ACTIVE";
  ASSERT_TRUE(tick(d));
  EXPECT_EQ(d.mode(), msg::MODE_HOLD) << "a restarted supervisor must start with a hold";
  // Until spot 1 is being servoed for 10 ticks, then SIGKILL again (before its "stitching").
  killed = false;
  int servo_ticks = 0;
  for (int i = 0; i < 3000 && !killed; ++i) {
    ASSERT_TRUE(tick(d));
    if (d.mode() == msg::MODE_SERVO && d.target_spot() == 1 && ++servo_ticks == 10) {
      ASSERT_NE(sup->Signal(SIGKILL, 5s), -1);
      killed = true;
    }
  }
  ASSERT_TRUE(killed) << "spot 1 never servoed";
  n += 30;

  // Run 3: resumes at spot 1, goes to DONE.
  run = 3;
  sup = StartSupervisor();
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_ACTIVE, 30s));
  ASSERT_TRUE(tick(d));
  EXPECT_EQ(d.mode(), msg::MODE_HOLD);
  bool done = false;
  for (int i = 0; i < 3000 && !done; ++i) {
    ASSERT_TRUE(tick(d));
    done = have_task && last_task.phase() == msg::PHASE_DONE;
  }
  ASSERT_TRUE(done) << "never reached DONE";
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  std::cout << ticks_run << " lockstep ticks with the supervisor in " << wall_s << " s wall ("
            << 1e3 * wall_s / ticks_run << " ms per tick round trip, including 2 restarts)\n";

  EXPECT_EQ(last_task.done_count(), 2u);
  EXPECT_EQ(last_task.failed_count(), 0u);
  EXPECT_EQ(last_task.spots()[0], msg::SPOT_DONE);
  EXPECT_EQ(last_task.spots()[1], msg::SPOT_DONE);
  // The jaw closed once on each spot over all runs: spot 0 in run 1 only (confirmed by the resume check in run 2),
  // spot 1 in run 3 only (run 2 was killed before its stitch).
  EXPECT_EQ(jaw_closes[1][0], 1);
  EXPECT_EQ(jaw_closes[2][0], 0) << "spot 0 stitched again after the restart";
  EXPECT_EQ(jaw_closes[2][1], 0);
  EXPECT_EQ(jaw_closes[3][1], 1);
  EXPECT_EQ(jaw_closes[3][0], 0);

  // A late joiner gets the latched task state.
  {
    hfv::dds::Participant late(po);
    hfv::dds::Reader<msg::TaskStatePubSubType> late_task(late, topics::kTaskState, state_qos, 4);
    msg::TaskState ts;
    ASSERT_TRUE(late_task.PopWait(ts, 20s)) << "no latched task state for a late joiner";
    EXPECT_EQ(ts.phase(), msg::PHASE_DONE);
    EXPECT_EQ(ts.done_count(), 2u);
  }

  // Clean shutdown on SIGTERM.
  const int st = sup->Signal(SIGTERM, 10s);
  ASSERT_NE(st, -1) << "no exit within 10 s of SIGTERM";
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << "wait status " << st;

  // The journal tells the same story.
  const auto j = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
  EXPECT_FALSE(j.torn_tail);
  int stitched = 0, resumed = 0, confirmed = 0, aborted = 0;
  for (const auto& r : j.records) {
    if (r.has_stitched()) {
      EXPECT_EQ(r.stitched().spot(), static_cast<uint32_t>(stitched));
      ++stitched;
      confirmed += r.stitched().metrics().confirmed_on_resume() ? 1 : 0;
    }
    resumed += r.has_resumed() ? 1 : 0;
    aborted += r.has_spot_aborted() ? 1 : 0;
  }
  EXPECT_EQ(stitched, 2);
  EXPECT_EQ(resumed, 2);
  EXPECT_EQ(confirmed, 1);
  EXPECT_EQ(aborted, 0);
  const std::string log2 = ReadText(Log(2));
  EXPECT_NE(log2.find("stitch of spot 0 unconfirmed"), std::string::npos) << log2;
}

TEST_F(SupervisorProcess, CorruptJournalIsRefusedAtStart) {
  fs::create_directories(journal_);
  {
    std::ofstream f(journal_ + "/journal.hfvj", std::ios::binary);
    f << "NOTAJOURNAL-------------------";
  }
  auto sup = StartSupervisor();
  const int st = sup->Signal(0, 10s);  // signal 0: just wait for the exit
  ASSERT_NE(st, -1) << "did not exit";
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 1);
  const std::string log = ReadText(Log(1));
  EXPECT_NE(log.find("not an hfv journal"), std::string::npos) << log;
}

// One supervisor per journal: a second one started on the same journal directory exits 1 at once, naming the
// first one's pid, and leaves the journal as it was.
TEST_F(SupervisorProcess, SecondSupervisorOnTheSameJournalExits1NamingTheHolder) {
  hfv::dds::ParticipantOptions po;
  po.domain_id = g_domain;
  po.name = "hfv-test-heartbeats";
  hfv::dds::Participant p(po);
  hfv::dds::Reader<msg::HeartbeatPubSubType> heartbeats(
      p, topics::kHeartbeat, hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kStatus), 256);
  auto first = StartSupervisor();
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, first->pid(), msg::SERVICE_STARTING, 30s)) << "no STARTING heartbeat";
  const auto before = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
  auto second = StartSupervisor();
  const int st = second->Signal(0, 20s);
  ASSERT_NE(st, -1) << "the second supervisor did not exit";
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 1) << "wait status " << st;
  const std::string log = ReadText(Log(2));
  EXPECT_NE(log.find("held by pid " + std::to_string(first->pid())), std::string::npos) << log;
  const auto after = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
  EXPECT_EQ(after.file_bytes, before.file_bytes) << "the second supervisor touched the journal";
  EXPECT_EQ(first->Signal(0, 100ms), -1) << "the first supervisor exited";
  const int st1 = first->Signal(SIGTERM, 10s);
  EXPECT_TRUE(WIFEXITED(st1) && WEXITSTATUS(st1) == 0) << "wait status " << st1;
}

// An append that fails (injected: ENOSPC, a full disk, or EIO, a failing device; half the record written) puts
// the task in FAULT with the directive a hold from then on; a supervisor restarted on the same journal (without
// the fault) cuts the torn record off, resumes through a hold and finishes every spot, each stitched once.
class JournalFailure : public SupervisorProcess, public ::testing::WithParamInterface<const char*> {};

TEST_P(JournalFailure, GoesToFaultWithTheArmHeldThenARestartResumes) {
  const std::string err = GetParam();
  hfv::dds::ParticipantOptions po;
  po.domain_id = g_domain + 1;
  po.name = "hfv-test-sim-controller";
  hfv::dds::Participant p(po);
  const std::string status_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kStatus);
  const std::string command_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kCommand);
  const std::string state_qos = hfv::dds::QosProfileName("lockstep", hfv::dds::QosClass::kState);
  hfv::dds::Reader<msg::HeartbeatPubSubType> heartbeats(p, topics::kHeartbeat, status_qos, 256);
  hfv::dds::Writer<msg::ClockPubSubType> clock(p, topics::kClock, status_qos);
  hfv::dds::Writer<msg::ControlStatusPubSubType> status(p, topics::kControlStatus, status_qos);
  hfv::dds::Reader<msg::DirectivePubSubType> directives(p, topics::kDirective, command_qos, 256);
  hfv::dds::Reader<msg::TaskStatePubSubType> task(p, topics::kTaskState, state_qos, 64);
  const int domain = g_domain + 1;
  auto start = [&](const std::vector<std::string>& extra) {
    ++runs_;
    std::vector<std::string> args{g_supervisor, "--config", config_, "--domain", std::to_string(domain), "--clock",
                                  "lockstep", "--journal", journal_, "--startup-timeout-s", "60"};
    args.insert(args.end(), extra.begin(), extra.end());
    return std::make_unique<Process>(args, Log(runs_));
  };
  // The 6th record fails: after the start, home and the first spot's selection, before its stitch.
  auto sup = start({"--inject-journal-error", err + ":5"});
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_ACTIVE, 30s)) << "no ACTIVE heartbeat";
  ASSERT_TRUE(directives.WaitForMatched(1, 20s));
  ASSERT_TRUE(status.WaitForMatched(1, 20s));

  FakeController ctl;
  uint64_t n = 0;
  std::map<int, int> jaw_closes;  // spot -> closes, over both runs
  bool jaw_closed = false;
  msg::TaskState last_task;
  auto tick = [&](msg::Directive& d) {
    msg::Clock c;
    hfv::dds::Stamp(c, n, static_cast<int64_t>(n) * kTickNs);
    c.mode(msg::CLOCK_MODE_LOCKSTEP);
    c.sim_time_ns(static_cast<int64_t>(n) * kTickNs);
    c.steps_per_tick(33);
    c.physics_step_s(1e-3);
    EXPECT_TRUE(clock.Write(c));
    const bool got = directives.PopUntil(d, [&](const msg::Directive& m) { return m.header().tick() >= n; }, 15s);
    EXPECT_TRUE(got) << "no directive for tick " << n;
    if (!got) return false;
    msg::TaskState ts;
    while (task.Pop(ts)) last_task = ts;
    const bool closed = d.jaw_rad() < -0.1;
    if (closed && !jaw_closed) jaw_closes[d.target_spot()]++;
    jaw_closed = closed;
    msg::ControlStatus s;
    hfv::dds::Stamp(s, n, static_cast<int64_t>(n) * kTickNs);
    ctl.Respond(d, s);
    EXPECT_TRUE(status.Write(s));
    ++n;
    return true;
  };
  msg::Directive d;
  bool faulted = false;
  for (int i = 0; i < 3000 && !faulted; ++i) {
    ASSERT_TRUE(tick(d));
    faulted = last_task.phase() == msg::PHASE_FAULT;
  }
  ASSERT_TRUE(faulted) << "the injected " << err << " did not bring FAULT";
  // Held: every directive after the FAULT is a hold, and the supervisor keeps running.
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(tick(d));
    EXPECT_EQ(d.mode(), msg::MODE_HOLD) << "tick " << n;
  }
  EXPECT_EQ(sup->Signal(0, 100ms), -1) << "the supervisor exited in FAULT";
  const std::string log1 = ReadText(Log(runs_));
  const std::string text = err == "ENOSPC" ? "No space left on device" : "Input/output error";
  EXPECT_NE(log1.find(text), std::string::npos) << "the FAULT does not name the error: " << log1;
  const auto torn = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
  EXPECT_TRUE(torn.torn_tail) << "the injected failure left no torn record";
  EXPECT_EQ(torn.records.size(), 5u);
  const int st = sup->Signal(SIGTERM, 10s);
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << "wait status " << st;

  // The restart resumes: a hold first, then every spot, each stitched once.
  n += 30;
  sup = start({});
  ASSERT_TRUE(AwaitHeartbeat(heartbeats, sup->pid(), msg::SERVICE_ACTIVE, 30s)) << "restarted supervisor not ACTIVE";
  ASSERT_TRUE(tick(d));
  EXPECT_EQ(d.mode(), msg::MODE_HOLD) << "a restarted supervisor must start with a hold";
  bool done = false;
  for (int i = 0; i < 3000 && !done; ++i) {
    ASSERT_TRUE(tick(d));
    done = last_task.phase() == msg::PHASE_DONE;
  }
  ASSERT_TRUE(done) << "the restarted supervisor never reached DONE (phase " << last_task.phase() << ")";
  EXPECT_EQ(last_task.done_count(), 2u);
  EXPECT_EQ(last_task.failed_count(), 0u);
  EXPECT_EQ(jaw_closes[0], 1);
  EXPECT_EQ(jaw_closes[1], 1);
  EXPECT_NE(ReadText(Log(runs_)).find("torn tail cut off"), std::string::npos) << ReadText(Log(runs_));
  const int st2 = sup->Signal(SIGTERM, 10s);
  EXPECT_TRUE(WIFEXITED(st2) && WEXITSTATUS(st2) == 0) << "wait status " << st2;
  const auto j = hfv::journal::ReadJournal(journal_ + "/journal.hfvj");
  EXPECT_FALSE(j.torn_tail);
  int stitched = 0;
  for (const auto& r : j.records) stitched += r.has_stitched() ? 1 : 0;
  EXPECT_EQ(stitched, 2);
}

INSTANTIATE_TEST_SUITE_P(Errno, JournalFailure, ::testing::Values("ENOSPC", "EIO"));

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--domain") == 0 && i + 1 < argc) g_domain = std::atoi(argv[++i]);
    if (std::strcmp(argv[i], "--supervisor") == 0 && i + 1 < argc) g_supervisor = argv[++i];
  }
  return RUN_ALL_TESTS();
}
