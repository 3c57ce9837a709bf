// The supervisor's state machine with its real journal (files, fsync) against a synthetic controller:
// happy path, aborts, timeout, holds, and the resume rule after a crash at every point of a spot.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <sstream>

#include "config/system_config.hpp"
#include "journal/journal.hpp"
#include "model/supervisor_params.hpp"
#include "supervisor/sequencer.hpp"

namespace hfv::supervisor {
namespace {

namespace fs = std::filesystem;
constexpr int64_t kTickNs = 33'000'000;

Params TestParams() {
  Params p;
  p.spot_count = 5;
  p.f_d_n = 0.5;
  p.f_max_n = 3.0;
  p.dwell_s = 1.0;
  p.servo_timeout_s = 10.0;
  p.home_timeout_s = 5.0;
  p.max_retries = 1;
  p.servo_error_threshold_px = 0.3;
  p.force_guard_lookahead_s = 0.05;
  p.resume_check_timeout_s = 3.0;
  p.hold_fault_s = 30.0;
  p.config_name = "test";
  return p;
}

// A stand-in for hfv-controller: answers each directive with the status of that tick. Home and retract
// converge after a few ticks; servo touches the skin after `approach_ticks`, then the force settles onto f_d
// and the servo error decays. In HOLD everything stays as it is (the arm is held still).
struct FakeController {
  double f_d = 0.5;
  int home_ticks = 8;
  int retract_ticks = 4;
  int approach_ticks = 15;
  Mode mode = Mode::kHold;
  int spot = -1;
  int ticks = 0;
  bool contact = false;
  double force = 0;
  double servo_error = 5;
  uint32_t own_hold_reason = kHoldNone;  // != none: the controller holds for its own reason (e.g. stale input)
  // Fault injection: may change force / contact after the model, per tick (spot, ticks in mode).
  std::function<void(FakeController&)> inject;

  StatusSample Respond(const StepOutput& d) {
    if (d.mode != mode || d.target_spot != spot) {
      mode = d.mode;
      spot = d.target_spot;
      ticks = 0;
    } else {
      ++ticks;
    }
    bool converged = false;
    switch (mode) {
      case Mode::kHome:
        contact = false;
        force = 0;
        servo_error = 5;
        converged = ticks >= home_ticks;
        break;
      case Mode::kRetract:
        contact = false;
        force = 0;
        converged = ticks >= retract_ticks;
        break;
      case Mode::kServo:
        if (!contact && ticks >= approach_ticks) contact = true;
        if (contact) force += 0.3 * (f_d - force);
        servo_error = std::max(0.05, servo_error * 0.8);
        break;
      case Mode::kHold:
        break;
    }
    if (inject) inject(*this);
    StatusSample s;
    s.present = true;
    s.mode = mode;
    s.target_spot = spot;
    s.force_n = force;
    s.in_contact = contact;
    s.servo_error_px = servo_error;
    s.converged = converged;
    s.holding = mode == Mode::kHold || own_hold_reason != kHoldNone;
    s.hold_reason = own_hold_reason != kHoldNone ? own_hold_reason : (s.holding ? kHoldDirective : kHoldNone);
    return s;
  }
};

// The supervisor (Sequencer on a real journal directory) in a lockstep loop with the fake controller:
// tick n steps on status(n-1); a crash destroys the Sequencer, a restart makes a new one on the same directory.
class Rig {
 public:
  explicit Rig(Params p) : params_(std::move(p)) {
    char tmpl[] = "/tmp/hfv_supervisor_test_XXXXXX";
    EXPECT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    Start();
  }
  ~Rig() { fs::remove_all(dir_); }

  void Start() {
    seq_ = std::make_unique<Sequencer>(params_, dir_);
    have_status_ = false;  // a (re)started supervisor's first tick uses the initial state
    ++runs_;
  }
  void Crash() { seq_.reset(); }

  void Tick() {
    StepInput in;
    in.sim_time_ns = n_ * kTickNs;
    in.status = status_;
    in.status.present = have_status_ && !drop_status_;
    in.request = request;
    request = OperatorRequest{};  // one tick
    seq_->Step(in, &out_);
    const bool closed = out_.jaw_rad == params_.jaw_closed_rad;
    if (closed && !jaw_was_closed_) {
      jaw_closes_[out_.target_spot]++;
      jaw_closes_by_run_[runs_][out_.target_spot]++;
      // The "stitching" record is on disk before this directive could be published.
      const auto j = journal::ReadJournal(Sequencer::JournalPath(dir_));
      EXPECT_TRUE(!j.records.empty() && j.records.back().has_stitching() &&
                  static_cast<int>(j.records.back().stitching().spot()) == out_.target_spot)
          << "jaw closed on spot " << out_.target_spot << " before 'stitching' was journalled";
    }
    jaw_was_closed_ = closed;
    if (phases_.empty() || phases_.back() != out_.phase) phases_.push_back(out_.phase);
    trace_ << n_ << ' ' << static_cast<int>(out_.mode) << ' ' << out_.target_spot << ' ' << out_.jaw_rad << ' '
           << static_cast<int>(out_.phase) << '\n';
    status_ = controller.Respond(out_);
    have_status_ = true;
    ++n_;
  }

  /// Ticks until pred(out) holds (checked after each tick) or max_ticks pass; true if it held.
  bool RunUntil(const std::function<bool(const StepOutput&)>& pred, int max_ticks = 20000) {
    for (int i = 0; i < max_ticks; ++i) {
      Tick();
      if (pred(out_)) return true;
    }
    return false;
  }
  bool RunToEnd() {
    return RunUntil([](const StepOutput& o) { return o.phase == Phase::kDone || o.phase == Phase::kFault; });
  }

  std::vector<journal::Record> Records() const { return journal::ReadJournal(Sequencer::JournalPath(dir_)).records; }
  static std::vector<journal::Record> Of(const std::vector<journal::Record>& rs, journal::Record::KindCase k) {
    std::vector<journal::Record> v;
    for (const auto& r : rs) {
      if (r.kind_case() == k) v.push_back(r);
    }
    return v;
  }

  FakeController controller;
  bool drop_status_ = false;
  OperatorRequest request;  ///< sent with the next tick only
  void Send(uint32_t action) {
    request.action = action;
    request.request_id = ++request_ids_;
    request.origin = "test";
  }
  const StepOutput& out() const { return out_; }
  const std::string& dir() const { return dir_; }
  const Params& params() const { return params_; }
  std::map<int, int> jaw_closes_;
  std::map<int, std::map<int, int>> jaw_closes_by_run_;
  std::vector<Phase> phases_;
  std::ostringstream trace_;
  int64_t n_ = 0;
  Sequencer& seq() { return *seq_; }

 private:
  Params params_;
  std::string dir_;
  std::unique_ptr<Sequencer> seq_;
  StepOutput out_;
  StatusSample status_;
  bool have_status_ = false;
  bool jaw_was_closed_ = false;
  int runs_ = 0;
  uint64_t request_ids_ = 0;
};

bool Contains(const std::vector<Phase>& seq, const std::vector<Phase>& sub) {
  size_t j = 0;
  for (Phase p : seq) {
    if (j < sub.size() && p == sub[j]) ++j;
  }
  return j == sub.size();
}

TEST(TaskMachine, ParamsFromTheDefaultConfig) {
  const auto system = hfv::config::LoadSystemConfig("configs/default.pbtxt");
  const Params p = hfv::model::MakeSupervisorParams(system);
  EXPECT_EQ(p.spot_count, 5);
  EXPECT_DOUBLE_EQ(p.f_d_n, system.task().f_d_n());
  EXPECT_DOUBLE_EQ(p.f_max_n, system.task().f_max_n());
  EXPECT_DOUBLE_EQ(p.dwell_s, system.task().dwell_s());
  EXPECT_EQ(p.max_retries, system.task().max_retries());
  EXPECT_DOUBLE_EQ(p.jaw_closed_rad, system.psm().jaw().lower_rad());
  EXPECT_LT(p.jaw_closed_rad, p.jaw_rest_rad);
  EXPECT_GT(p.jaw_open_rad, p.jaw_rest_rad);
  EXPECT_LE(p.jaw_open_rad, system.psm().jaw().upper_rad());
  auto two = system;
  two.mutable_task()->set_spots_to_visit(2);
  EXPECT_EQ(hfv::model::MakeSupervisorParams(two).spot_count, 2);
}

TEST(TaskMachine, HappyPathOverFiveSpots) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunToEnd());
  const auto& o = rig.out();
  EXPECT_EQ(o.phase, Phase::kDone);
  EXPECT_EQ(o.done_count, 5);
  EXPECT_EQ(o.failed_count, 0);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(rig.jaw_closes_[i], 1) << "spot " << i;
    EXPECT_EQ(o.colours[i], SpotColour::kDone);
    EXPECT_EQ(o.attempts[i], 1u);
  }
  EXPECT_TRUE(Contains(rig.phases_, {Phase::kInit, Phase::kHome, Phase::kSelect, Phase::kServo, Phase::kContactDwell,
                                     Phase::kStitch, Phase::kRetract, Phase::kHome, Phase::kSelect, Phase::kServo,
                                     Phase::kDone}));
  const auto rs = rig.Records();
  const auto stitched = rig.Of(rs, journal::Record::kStitched);
  const auto stitching = rig.Of(rs, journal::Record::kStitching);
  ASSERT_EQ(stitched.size(), 5u);
  ASSERT_EQ(stitching.size(), 5u);
  const Params& p = rig.params();
  for (int i = 0; i < 5; ++i) {
    SCOPED_TRACE("spot " + std::to_string(i));
    EXPECT_EQ(stitched[i].stitched().spot(), static_cast<uint32_t>(i));  // in order, none skipped
    EXPECT_LT(stitching[i].seq(), stitched[i].seq());
    const auto& m = stitched[i].stitched().metrics();
    // Contact after approach_ticks + 1 status ticks of SERVO (status lags the directive by one tick).
    EXPECT_NEAR(m.time_to_contact_s(), (rig.controller.approach_ticks + 1) * kTickNs * 1e-9, kTickNs * 1e-9 + 1e-9);
    EXPECT_NEAR(m.dwell_mean_force_n(), p.f_d_n, p.force_band_fraction * p.f_d_n);
    EXPECT_GE(m.dwell_s() + 1e-9, p.dwell_s);
    EXPECT_LE(m.servo_error_px(), p.servo_error_threshold_px);
    EXPECT_GE(m.dwell_min_force_n(), p.f_d_n * (1 - p.sample_band_fraction));
    EXPECT_FALSE(m.confirmed_on_resume());
    EXPECT_GT(m.time_to_done_s(), m.time_to_contact_s() + p.dwell_s + 2 * p.jaw_phase_s - 2 * kTickNs * 1e-9);
  }
  EXPECT_EQ(rig.Of(rs, journal::Record::kRunDone).size(), 1u);
  EXPECT_EQ(rig.Of(rs, journal::Record::kRetracted).size(), 5u);
  // The snapshot agrees with the journal.
  const auto snap = journal::ReadSnapshot(Sequencer::SnapshotPath(rig.dir()));
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->last_seq() + 1, rs.size());
  EXPECT_TRUE(snap->run_done());
  ASSERT_EQ(snap->spots_size(), 5);
  for (const auto& s : snap->spots()) EXPECT_EQ(s.state(), journal::SPOT_STATE_DONE);

  // Lockstep determinism: the same inputs give the same directives, tick by tick.
  Rig again(TestParams());
  ASSERT_TRUE(again.RunToEnd());
  EXPECT_EQ(again.trace_.str(), rig.trace_.str());
}

TEST(TaskMachine, ForceAboveFmaxAbortsRetriesThenFails) {
  Rig rig(TestParams());
  // Spot 1 presses too hard after a few ticks of contact, on every attempt.
  int contact_ticks = 0;
  rig.controller.inject = [&](FakeController& c) {
    if (c.mode == Mode::kServo && c.spot == 1 && c.contact) {
      if (++contact_ticks > 5) c.force = 3.2;
    } else {
      contact_ticks = 0;
    }
  };
  ASSERT_TRUE(rig.RunToEnd());
  const auto& o = rig.out();
  EXPECT_EQ(o.phase, Phase::kDone);
  EXPECT_EQ(o.done_count, 4);
  EXPECT_EQ(o.failed_count, 1);
  EXPECT_EQ(o.colours[1], SpotColour::kFailed);
  EXPECT_EQ(o.attempts[1], 2u);  // max_retries = 1: the first attempt and one retry
  EXPECT_EQ(rig.jaw_closes_[1], 0);
  for (int i : {0, 2, 3, 4}) EXPECT_EQ(rig.jaw_closes_[i], 1);
  const auto rs = rig.Records();
  const auto aborts = rig.Of(rs, journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 2u);
  for (const auto& a : aborts) {
    EXPECT_EQ(a.spot_aborted().spot(), 1u);
    EXPECT_EQ(a.spot_aborted().reason(), journal::FORCE_LIMIT);
    EXPECT_DOUBLE_EQ(a.spot_aborted().force_n(), 3.2);
  }
  const auto failed = rig.Of(rs, journal::Record::kSpotFailed);
  ASSERT_EQ(failed.size(), 1u);
  EXPECT_EQ(failed[0].spot_failed().spot(), 1u);
  EXPECT_EQ(failed[0].spot_failed().reason(), journal::RETRIES_EXHAUSTED);
  // Each abort is followed by a retract before anything else of that spot.
  for (const auto& a : aborts) {
    bool retracted = false;
    for (const auto& r : rs) {
      if (r.seq() <= a.seq()) continue;
      if (r.has_retracted()) { retracted = true; break; }
      EXPECT_FALSE(r.has_spot_selected() || r.has_stitching()) << "seq " << r.seq() << " before the retract";
    }
    EXPECT_TRUE(retracted);
  }
}

TEST(TaskMachine, AbortsOnTheStepAfterTheForceLimitWithARetract) {
  Params p = TestParams();
  p.max_retries = 0;
  Rig rig(p);
  rig.controller.inject = [](FakeController& c) {
    if (c.mode == Mode::kServo && c.spot == 0 && c.contact && c.ticks > 20) c.force = 3.01;
  };
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.mode == Mode::kServo && o.target_spot == 0; }));
  // Run until the controller's status carries the excessive force; the next directive must be a retract.
  for (int i = 0; i < 2000 && !(rig.controller.force > 3.0); ++i) rig.Tick();
  ASSERT_GT(rig.controller.force, 3.0);
  rig.Tick();
  EXPECT_EQ(rig.out().mode, Mode::kRetract);
  EXPECT_EQ(rig.out().colours[0], SpotColour::kFailed);  // no retries left
}

TEST(TaskMachine, PredictedForceAbortsBeforeFmax) {
  Params p = TestParams();
  p.max_retries = 0;
  Rig rig(p);
  // Spot 0: once in contact, the force climbs 30 N/s (1 N per tick), which the guard must stop before 3 N.
  double max_seen = 0;
  rig.controller.inject = [&](FakeController& c) {
    if (c.mode == Mode::kServo && c.spot == 0 && c.contact) c.force = 0.5 + 1.0 * std::max(0, c.ticks - 20);
    if (c.mode == Mode::kServo && c.spot == 0) max_seen = std::max(max_seen, c.force);
  };
  ASSERT_TRUE(rig.RunToEnd());
  const auto rs = rig.Records();
  const auto aborts = rig.Of(rs, journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::FORCE_PREDICTED);
  EXPECT_LE(aborts[0].spot_aborted().force_n(), p.f_max_n);
  // 0.5 N + 1 N per tick: at 1.5 N the rate is 1 N / 33 ms = 30.3 N/s, so 1.5 + 30.3 * 0.05 = 3.02 N > f_max
  // is predicted, one tick before the force itself (2.5 N, then 3.5 N) would get there.
  EXPECT_DOUBLE_EQ(aborts[0].spot_aborted().force_n(), 1.5);
  EXPECT_LT(max_seen, p.f_max_n);
  EXPECT_EQ(rig.out().failed_count, 1);
  EXPECT_EQ(rig.out().done_count, 4);
}

TEST(TaskMachine, ServoTimeoutAbortsAfterServoTimeoutSeconds) {
  Params p = TestParams();
  p.max_retries = 0;
  p.servo_timeout_s = 2.0;
  Rig rig(p);
  rig.controller.inject = [](FakeController& c) {
    if (c.spot == 2) {
      c.contact = false;  // never reaches the skin
      c.force = 0;
    }
  };
  ASSERT_TRUE(rig.RunToEnd());
  const auto rs = rig.Records();
  const auto aborts = rig.Of(rs, journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::SERVO_TIMEOUT);
  EXPECT_EQ(aborts[0].spot_aborted().spot(), 2u);
  int64_t selected_ns = -1;
  for (const auto& s : rig.Of(rs, journal::Record::kSpotSelected)) {
    if (s.spot_selected().spot() == 2) selected_ns = s.sim_time_ns();
  }
  ASSERT_GE(selected_ns, 0);
  const double waited = (aborts[0].sim_time_ns() - selected_ns) * 1e-9;
  EXPECT_GT(waited, p.servo_timeout_s);
  EXPECT_LE(waited, p.servo_timeout_s + 2 * kTickNs * 1e-9);
  EXPECT_EQ(rig.out().done_count, 4);
  EXPECT_EQ(rig.out().colours[2], SpotColour::kFailed);
  EXPECT_EQ(rig.jaw_closes_[2], 0);
}

TEST(TaskMachine, AHoldInServoEndsTheAttemptAndTheSpotIsApproachedAgainFromHome) {
  Params p = TestParams();
  p.servo_timeout_s = 3.0;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo && o.target_spot == 1; }));
  rig.drop_status_ = true;  // the controller's status stops arriving (lockstep wait timed out)
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  EXPECT_EQ(rig.out().mode, Mode::kHold);
  EXPECT_EQ(rig.out().hold_reason, kHoldStaleInput);
  for (int i = 0; i < 150; ++i) rig.Tick();  // 5 s > servo_timeout_s, in HOLD
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  rig.drop_status_ = false;
  // Held 5 s, longer than servo_timeout_s: the hold time did not count, so the abort is the hold's, not a timeout.
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase != Phase::kHold; }));
  EXPECT_EQ(rig.out().phase, Phase::kRetract);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo; }));
  EXPECT_EQ(rig.out().target_spot, 1);
  EXPECT_EQ(rig.out().attempts[1], 2u);
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 5);
  const auto aborts = rig.Of(rig.Records(), journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().spot(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::HOLD_INTERRUPTED);
  // Between the abort and the new selection of spot 1 the tool retracted and reached home.
  bool retracted = false, home = false, reselected = false;
  for (const auto& r : rig.Records()) {
    if (r.sim_time_ns() < aborts[0].sim_time_ns()) continue;
    retracted = retracted || r.has_retracted();
    home = home || (retracted && r.has_home_reached());
    reselected = reselected || (home && r.has_spot_selected() && r.spot_selected().spot() == 1);
  }
  EXPECT_TRUE(reselected);
}

TEST(TaskMachine, AHoldThatKeepsReturningFailsTheSpotAfterMaxRetriesAndTheRunGoesOn) {
  // Features lost at the same point of every approach: each approach is held, aborted and redone; after
  // max_retries + 1 aborts the spot fails and the next spots are done.
  Rig rig(TestParams());
  int approaches = 0;
  bool was_approaching = false;
  for (int i = 0; i < 4000 && rig.out().phase != Phase::kDone; ++i) {
    const bool approaching = rig.out().phase == Phase::kServo && rig.out().target_spot == 2;
    rig.controller.own_hold_reason = approaching ? 5u : kHoldNone;  // HOLD_FEATURES_INVALID
    if (approaching && !was_approaching) ++approaches;
    was_approaching = approaching;
    rig.Tick();
  }
  EXPECT_EQ(rig.out().phase, Phase::kDone);
  EXPECT_EQ(rig.out().done_count, 4);
  EXPECT_EQ(rig.out().colours[2], SpotColour::kFailed);
  const auto aborts = rig.Of(rig.Records(), journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 2u);
  for (const auto& a : aborts) EXPECT_EQ(a.spot_aborted().reason(), journal::HOLD_INTERRUPTED);
  EXPECT_EQ(approaches, 2);  // max_retries + 1 approaches of spot 2, each from home
}

TEST(TaskMachine, ControllerHoldingForItsOwnReasonHoldsTheTask) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kContactDwell && o.target_spot == 0; }));
  constexpr uint32_t kForceUnhealthy = 4;  // HOLD_FORCE_UNHEALTHY
  rig.controller.own_hold_reason = kForceUnhealthy;
  rig.Tick();  // directive computed before the controller started holding
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  EXPECT_EQ(rig.out().mode, Mode::kHold);
  EXPECT_EQ(rig.out().hold_reason, kForceUnhealthy);
  for (int i = 0; i < 20; ++i) rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  rig.controller.own_hold_reason = kHoldNone;
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(rig.jaw_closes_[i], 1);
  const auto aborts = rig.Of(rig.Records(), journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::HOLD_INTERRUPTED);
}

TEST(TaskMachine, AHoldDuringStitchIsConfirmedByTheResumeCheckWithoutASecondJawCycle) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kStitch && o.target_spot == 3; }));
  rig.drop_status_ = true;
  for (int i = 0; i < 10; ++i) rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  rig.drop_status_ = false;
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 5);
  EXPECT_EQ(rig.jaw_closes_[3], 1);
  const auto stitched = rig.Of(rig.Records(), journal::Record::kStitched);
  ASSERT_EQ(stitched.size(), 5u);
  EXPECT_TRUE(stitched[3].stitched().metrics().confirmed_on_resume());
}

// ---- crash and resume ----

enum class CrashPoint { kServo, kDwell, kBetweenStitchingAndStitched, kAfterStitched, kHomeBetweenSpots };

struct CrashCase {
  CrashPoint point;
  const char* name;
};

class ResumeAfterCrash : public ::testing::TestWithParam<CrashCase> {};

TEST_P(ResumeAfterCrash, ResumesAtTheNextUnfinishedSpotNeverStitchingTwiceNorSkipping) {
  constexpr int kSpot = 2;
  Rig rig(TestParams());
  std::function<bool(const StepOutput&)> at;
  switch (GetParam().point) {
    case CrashPoint::kServo:
      at = [](const StepOutput& o) { return o.phase == Phase::kServo && o.target_spot == kSpot; };
      break;
    case CrashPoint::kDwell:
      at = [](const StepOutput& o) { return o.phase == Phase::kContactDwell && o.target_spot == kSpot; };
      break;
    case CrashPoint::kBetweenStitchingAndStitched:
      at = [&](const StepOutput& o) { return o.phase == Phase::kStitch && o.target_spot == kSpot; };
      break;
    case CrashPoint::kAfterStitched:
      at = [](const StepOutput& o) { return o.phase == Phase::kRetract && o.colours[kSpot] == SpotColour::kDone; };
      break;
    case CrashPoint::kHomeBetweenSpots:
      at = [](const StepOutput& o) { return o.phase == Phase::kHome && o.done_count == kSpot + 1; };
      break;
  }
  ASSERT_TRUE(rig.RunUntil(at));
  for (int i = 0; i < 3; ++i) rig.Tick();  // a few ticks into that point
  ASSERT_TRUE(at(rig.out())) << "left the crash point too early";
  const auto before = rig.Records();
  const size_t stitched_before = rig.Of(before, journal::Record::kStitched).size();
  rig.Crash();
  rig.Start();

  // A restarted supervisor never goes straight into motion.
  rig.Tick();
  EXPECT_EQ(rig.out().mode, Mode::kHold);
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  const auto resumed = rig.Of(rig.Records(), journal::Record::kResumed);
  ASSERT_EQ(resumed.size(), 1u);
  const bool unconfirmed = GetParam().point == CrashPoint::kBetweenStitchingAndStitched;
  EXPECT_EQ(resumed[0].resumed().unconfirmed_stitch_spot(), unconfirmed ? kSpot : -1);

  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().phase, Phase::kDone);
  EXPECT_EQ(rig.out().done_count, 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(rig.jaw_closes_[i], 1) << "spot " << i << " jaw cycles";
  const auto rs = rig.Records();
  const auto stitched = rig.Of(rs, journal::Record::kStitched);
  ASSERT_EQ(stitched.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(stitched[i].stitched().spot(), static_cast<uint32_t>(i));
  EXPECT_EQ(stitched[kSpot].stitched().metrics().confirmed_on_resume(), unconfirmed);
  EXPECT_TRUE(rig.Of(rs, journal::Record::kSpotAborted).empty());
  if (unconfirmed) {
    EXPECT_EQ(rig.jaw_closes_by_run_[2][kSpot], 0) << "second jaw cycle after the restart";
    EXPECT_EQ(stitched_before, static_cast<size_t>(kSpot));
  }
  // The whole journal replays consistently (Apply refuses a spot stitched twice).
  EXPECT_NO_THROW(Replay(rs, 5));
}

INSTANTIATE_TEST_SUITE_P(
    CrashPoints, ResumeAfterCrash,
    ::testing::Values(CrashCase{CrashPoint::kServo, "Servo"}, CrashCase{CrashPoint::kDwell, "Dwell"},
                      CrashCase{CrashPoint::kBetweenStitchingAndStitched, "BetweenStitchingAndStitched"},
                      CrashCase{CrashPoint::kAfterStitched, "AfterStitched"},
                      CrashCase{CrashPoint::kHomeBetweenSpots, "HomeBetweenSpots"}),
    [](const ::testing::TestParamInfo<CrashCase>& param_info) { return std::string(param_info.param.name); });

TEST(TaskMachine, FailedResumeCheckRetriesTheSpot) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kStitch && o.target_spot == 1; }));
  rig.Crash();
  // While the supervisor was down the tool lost contact (e.g. the skin moved).
  rig.controller.contact = false;
  rig.controller.force = 0;
  rig.Start();
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 5);
  const auto rs = rig.Records();
  const auto aborts = rig.Of(rs, journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::RESUME_CHECK_FAILED);
  EXPECT_EQ(aborts[0].spot_aborted().spot(), 1u);
  // The retried attempt stitches with its own jaw cycle; "stitched" exactly once.
  EXPECT_EQ(rig.jaw_closes_by_run_[2][1], 1);
  const auto stitched = rig.Of(rs, journal::Record::kStitched);
  ASSERT_EQ(stitched.size(), 5u);
  EXPECT_FALSE(stitched[1].stitched().metrics().confirmed_on_resume());
  EXPECT_EQ(stitched[1].stitched().metrics().attempts(), 2u);
}

TEST(TaskMachine, RestartAfterDoneStaysDone) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunToEnd());
  rig.Crash();
  rig.Start();
  for (int i = 0; i < 30; ++i) {
    rig.Tick();
    EXPECT_EQ(rig.out().phase, Phase::kDone);
    EXPECT_EQ(rig.out().mode, Mode::kHold);
  }
  EXPECT_EQ(rig.Of(rig.Records(), journal::Record::kStitched).size(), 5u);
}

TEST(TaskMachine, TornJournalTailIsCutAndTheRunResumes) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kContactDwell && o.target_spot == 1; }));
  rig.Crash();
  {
    // A crash in the middle of an append: half a frame at the end of the file.
    std::ofstream f(Sequencer::JournalPath(rig.dir()), std::ios::binary | std::ios::app);
    const char partial[7] = {40, 0, 0, 0, 1, 2, 3};
    f.write(partial, sizeof(partial));
  }
  rig.Start();
  EXPECT_TRUE(rig.seq().open_report().torn_tail);
  EXPECT_EQ(rig.seq().open_report().torn_bytes, 7u);
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(rig.jaw_closes_[i], 1);
  const auto resumed = rig.Of(rig.Records(), journal::Record::kResumed);
  ASSERT_EQ(resumed.size(), 1u);
  EXPECT_EQ(resumed[0].resumed().torn_bytes_dropped(), 7u);
}

TEST(TaskMachine, CorruptJournalOrLostRecordsRefuseToResume) {
  Rig rig(TestParams());
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo && o.target_spot == 2; }));
  rig.Crash();
  const std::string path = Sequencer::JournalPath(rig.dir());
  std::string bytes;
  {
    std::ifstream f(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  const Params p = rig.params();
  // A flipped byte in the middle.
  std::string bad = bytes;
  bad[bytes.size() / 2] ^= 0x11;
  { std::ofstream(path, std::ios::binary | std::ios::trunc) << bad; }
  EXPECT_THROW(Sequencer(p, rig.dir()), journal::JournalError);
  // The journal cut back to an earlier record boundary while the snapshot knows the later records.
  { std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes; }
  const auto good = journal::ReadJournal(path);
  ASSERT_GE(good.records.size(), 4u);
  // Find the offset of the last record by re-reading shorter prefixes.
  size_t cut = bytes.size() - 1;
  while (journal::ReadJournal(path).records.size() == good.records.size() && cut > 8) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes.substr(0, cut);
    --cut;
  }
  const auto shorter = journal::ReadJournal(path);
  ASSERT_EQ(shorter.records.size(), good.records.size() - 1);
  // Make the truncation look clean (no torn tail): rewrite the exact prefix.
  { std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes.substr(0, shorter.valid_bytes); }
  try {
    Sequencer s(p, rig.dir());
    FAIL() << "resumed from a journal that lost a record";
  } catch (const journal::JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("records were lost"), std::string::npos) << e.what();
  }
  // A different spot count than the journal's run is refused too.
  { std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes; }
  Params three = p;
  three.spot_count = 3;
  EXPECT_THROW(Sequencer(three, rig.dir()), ReplayError);
}

TEST(Progress, ReplayRefusesAStitchTwiceAndAStitchedWithoutStitching) {
  std::vector<journal::Record> rs(1);
  rs[0].mutable_run_started()->set_spot_count(2);
  auto add = [&](auto fill) {
    journal::Record r;
    r.set_seq(rs.size());
    fill(r);
    rs.push_back(r);
  };
  add([](journal::Record& r) { r.mutable_spot_selected()->set_spot(0); });
  add([](journal::Record& r) { r.mutable_stitching()->set_spot(0); });
  add([](journal::Record& r) { r.mutable_stitched()->set_spot(0); });
  EXPECT_NO_THROW(Replay(rs, 2));
  auto twice = rs;
  journal::Record again;
  again.mutable_stitched()->set_spot(0);
  twice.push_back(again);
  EXPECT_THROW(Replay(twice, 2), ReplayError);
  auto without = rs;
  journal::Record st;
  st.mutable_stitched()->set_spot(1);
  without.push_back(st);
  EXPECT_THROW(Replay(without, 2), ReplayError);
  auto out_of_range = rs;
  journal::Record sel;
  sel.mutable_spot_selected()->set_spot(5);
  out_of_range.push_back(sel);
  EXPECT_THROW(Replay(out_of_range, 2), ReplayError);
}

}  // namespace
}  // namespace hfv::supervisor

namespace hfv::supervisor {
namespace {

std::vector<journal::OperatorCommand> OperatorRecords(const Rig& rig) {
  std::vector<journal::OperatorCommand> v;
  for (const auto& r : rig.Records()) {
    if (r.has_operator_command()) v.push_back(r.operator_command());
  }
  return v;
}

TEST(TaskMachineOperator, PauseHoldsWithoutTimeoutAndResumeRedoesTheApproachWithoutCountingIt) {
  Params p = TestParams();
  p.spot_count = 2;
  p.hold_fault_s = 2.0;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo; }));
  rig.Send(journal::PAUSE);
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  EXPECT_EQ(rig.out().mode, Mode::kHold);
  EXPECT_EQ(rig.out().hold_reason, kHoldOperator);
  EXPECT_TRUE(rig.seq().machine().paused());
  // Paused for twice hold_fault_s: no FAULT, still holding.
  for (int i = 0; i < static_cast<int>(2 * p.hold_fault_s * 1e9 / kTickNs); ++i) {
    rig.Tick();
    ASSERT_EQ(rig.out().phase, Phase::kHold) << "tick " << i;
  }
  rig.Send(journal::RESUME);
  rig.Tick();
  EXPECT_FALSE(rig.seq().machine().paused());
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().phase, Phase::kDone);
  EXPECT_EQ(rig.out().done_count, 2);
  const auto ops = OperatorRecords(rig);
  ASSERT_EQ(ops.size(), 2u);
  EXPECT_EQ(ops[0].action(), journal::PAUSE);
  EXPECT_TRUE(ops[0].applied());
  EXPECT_EQ(ops[0].origin(), "test");
  EXPECT_EQ(ops[1].action(), journal::RESUME);
  EXPECT_TRUE(ops[1].applied());
  const auto aborts = Rig::Of(rig.Records(), journal::Record::kSpotAborted);
  ASSERT_EQ(aborts.size(), 1u);
  EXPECT_EQ(aborts[0].spot_aborted().reason(), journal::OPERATOR_PAUSE);
  const auto progress = Replay(rig.Records(), 2);
  EXPECT_EQ(progress.spots[0].aborts, 0u) << "a pause is not a failed attempt";
  EXPECT_EQ(progress.spots[0].attempts, 2u);
  EXPECT_EQ(progress.last_operator_request, 2u);
}

TEST(TaskMachineOperator, RefusedRequestsAreJournalledAndChangeNothing) {
  Params p = TestParams();
  p.spot_count = 1;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kHome; }));
  rig.Send(journal::RESUME);  // not paused
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHome);
  rig.Send(journal::PAUSE);
  rig.Tick();
  rig.Send(journal::PAUSE);  // already paused
  rig.Tick();
  rig.Send(journal::RESUME);
  rig.Tick();
  const auto ops = OperatorRecords(rig);
  ASSERT_EQ(ops.size(), 4u);
  EXPECT_FALSE(ops[0].applied());
  EXPECT_NE(ops[0].note().find("not paused"), std::string::npos) << ops[0].note();
  EXPECT_TRUE(ops[1].applied());
  EXPECT_FALSE(ops[2].applied());
  EXPECT_NE(ops[2].note().find("already paused"), std::string::npos) << ops[2].note();
  EXPECT_TRUE(ops[3].applied());
  // A pause in HOME resumes in HOME: nothing aborted.
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().done_count, 1);
  EXPECT_TRUE(Rig::Of(rig.Records(), journal::Record::kSpotAborted).empty());
}

TEST(TaskMachineOperator, SkipFailsTheCurrentSpotAndGoesOnRefusedDuringAStitch) {
  Params p = TestParams();
  p.spot_count = 3;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo && o.target_spot == 0; }));
  rig.Send(journal::SKIP_SPOT);
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kRetract);
  EXPECT_EQ(rig.out().colours[0], SpotColour::kFailed);
  // Spot 1 in STITCH: a skip is refused, the stitch completes.
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kStitch && o.target_spot == 1; }));
  rig.Send(journal::SKIP_SPOT);
  rig.Tick();
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().phase, Phase::kDone);
  EXPECT_EQ(rig.out().failed_count, 1);
  EXPECT_EQ(rig.out().done_count, 2);
  const auto failed = Rig::Of(rig.Records(), journal::Record::kSpotFailed);
  ASSERT_EQ(failed.size(), 1u);
  EXPECT_EQ(failed[0].spot_failed().spot(), 0u);
  EXPECT_EQ(failed[0].spot_failed().reason(), journal::OPERATOR_SKIP);
  const auto ops = OperatorRecords(rig);
  ASSERT_EQ(ops.size(), 2u);
  EXPECT_TRUE(ops[0].applied());
  EXPECT_EQ(ops[0].spot(), 0);
  EXPECT_FALSE(ops[1].applied());
  EXPECT_NE(ops[1].note().find("in progress"), std::string::npos) << ops[1].note();
  EXPECT_EQ(rig.jaw_closes_[0], 0);
  EXPECT_EQ(rig.jaw_closes_[1], 1);
}

TEST(TaskMachineOperator, SkipWhilePausedRetractsAfterTheResume) {
  Params p = TestParams();
  p.spot_count = 2;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo; }));
  rig.Send(journal::PAUSE);
  rig.Tick();
  rig.Send(journal::SKIP_SPOT);
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kHold);
  EXPECT_EQ(rig.out().colours[0], SpotColour::kFailed);
  rig.Send(journal::RESUME);
  ASSERT_TRUE(rig.RunToEnd());
  EXPECT_EQ(rig.out().phase, Phase::kDone);
  EXPECT_EQ(rig.out().failed_count, 1);
  EXPECT_EQ(rig.out().done_count, 1);
  EXPECT_TRUE(Contains(rig.phases_, {Phase::kServo, Phase::kHold, Phase::kRetract, Phase::kHome, Phase::kSelect}));
}

TEST(TaskMachineOperator, AbortEndsTheRunInFaultAndLaterRequestsAreRefused) {
  Params p = TestParams();
  p.spot_count = 2;
  Rig rig(p);
  ASSERT_TRUE(rig.RunUntil([](const StepOutput& o) { return o.phase == Phase::kServo; }));
  rig.Send(journal::ABORT);
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kFault);
  EXPECT_EQ(rig.out().mode, Mode::kHold);
  EXPECT_NE(rig.seq().machine().fault_reason().find("aborted by the operator (test)"), std::string::npos)
      << rig.seq().machine().fault_reason();
  rig.Send(journal::RESUME);
  rig.Tick();
  EXPECT_EQ(rig.out().phase, Phase::kFault);
  const auto ops = OperatorRecords(rig);
  ASSERT_EQ(ops.size(), 2u);
  EXPECT_TRUE(ops[0].applied());
  EXPECT_FALSE(ops[1].applied());
  EXPECT_NE(ops[1].note().find("ended"), std::string::npos);
  const auto rs = rig.Records();
  ASSERT_GE(rs.size(), 2u);
  // The request is journalled before the fault it caused.
  EXPECT_EQ(Rig::Of(rs, journal::Record::kFault).size(), 1u);
  EXPECT_LT(Rig::Of(rs, journal::Record::kOperatorCommand)[0].seq(), Rig::Of(rs, journal::Record::kFault)[0].seq());
}

}  // namespace
}  // namespace hfv::supervisor
