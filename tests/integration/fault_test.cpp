// Fault injection on the real closed loop (docs/FAULTS.md, docs/METHOD.md §Tick, §Safety, §Tests): the six service
// binaries in lockstep inside the test's network namespace, a one-spot scene with a 5 s lockstep wall timeout. The
// test records hfv/ground_truth, hfv/sim_status, hfv/task_state, hfv/control_status, PSM1/ik_status, PSM1/servo_jp
// and PSM1/measured_js itself, injects one process fault per scenario and checks the safety invariants from that
// recording:
//   - the fault is detected: the sim holds (SIM_HOLD_LOCKSTEP_TIMEOUT after the wall timeout; the watchdog hold
//     begins at sim.watchdog_s of sim time after the last command);
//   - the arm is still during the hold (every joint speed < 1e-3 from 0.2 s of sim time after the hold began);
//   - the true contact force never exceeds task.f_max_n (the sim's force guard acts below it);
//   - after recovery (restart with the same arguments, or SIGCONT) the restarted service's first output is a
//     hold, the loop resumes and the spot completes: stitched exactly once (journal and task state), none
//     skipped.
// Bad and missing config files make every service exit 1 naming the file / field (no DDS involved).
// Measured times (hold in sim and wall time, recovery) are printed.
// Usage: fault_test --domain N --bin DIR (the build's services/ directory).
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <signal.h>
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "loop_harness.hpp"
#include "config/system_config.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "hfv/report/summary.pb.h"
#include "journal/journal.hpp"
#include "service/heartbeat.hpp"
#include "truncated_type.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using hfv::testing::ChildProcess;
using namespace std::chrono_literals;
using hfv::testing::Seconds;
using hfv::testing::SteadyClock;

int g_domain = 110;
std::string g_bin;

/// How far the true force may move from its value when an occlusion hold began while the arm is held in contact.
constexpr double kHeldForceBandN = 0.3;
/// Joint speed below which the arm counts as still (rad/s, m/s).
constexpr double kStillSpeed = 1e-3;
/// Occlusion windows (sim time, one-spot scene): one landmark while spot 0 is approached, all four in contact.
constexpr double kOcclusionOneStartS = 2.0;
constexpr double kOcclusionAllStartS = 5.0;

const char* const kServices[] = {"sim", "camera", "force", "controller", "ik", "supervisor"};



using hfv::testing::CommandRow;
using hfv::testing::JsRow;
using hfv::testing::SimStatusRow;
using hfv::testing::StatusRow;

/// The six services of one scenario (and hfv-ecm when it enables the view law) plus the test's own recording of the
/// run (tests/integration/loop_harness.hpp); `judge`: hfv-evaluate judges the run too.
class Rig : public hfv::testing::Loop {
 public:
  Rig(const std::string& name, const std::string& overlay, const std::string& clock = "lockstep", bool judge = false)
      : Loop(Options(name, overlay, clock, judge)) {}

 private:
  static hfv::testing::LoopOptions Options(const std::string& name, const std::string& overlay,
                                           const std::string& clock, bool judge) {
    hfv::testing::LoopOptions o;
    o.test = "fault";
    o.name = name;
    o.overlay = overlay;
    o.bin = g_bin;
    o.domain = g_domain;
    o.clock = clock;
    o.judge = judge;
    return o;
  }
};

const std::string kOneSpot = "task { spots_to_visit: 1 }\nsim { lockstep_wall_timeout_s: 5 }\n";
// The force-sensor and occlusion windows below are placed at sim times of the task's timeline with the told
// plate height: the first home move's calibration tilts (controller.marker_height_accept_sigma_m) would move
// the approach and the contact about a second later.
const std::string kToldPlateHeight = "controller { marker_height_accept_sigma_m: 0 }\n";

/// Waits until spot 0 has been servoed for `into_servo_s` of sim time (the tool is moving toward the skin).
bool WaitIntoServo(Rig& rig, double into_servo_s) {
  double servo_start_s = -1.0;
  return rig.WaitUntil(
      [&] {
        const msg::TaskState* t = rig.LatestTask();
        if (servo_start_s < 0.0 && t != nullptr && t->phase() == msg::PHASE_SERVO && t->current_spot() == 0) {
          servo_start_s = t->header().stamp_ns() * 1e-9;
        }
        return servo_start_s >= 0.0 && !rig.truth.empty() &&
               rig.truth.rbegin()->second.sim_s >= servo_start_s + into_servo_s;
      },
      180s, "spot 0 in SERVO");
}

hfv::testing::JournalCounts CountJournal(const Rig& rig) { return hfv::testing::CountJournal(rig.dir() + "/journal"); }
void ExpectCompletedOnce(const std::string& name, const Rig& rig) {
  hfv::testing::ExpectCompletedOnce(name, rig, rig.dir() + "/journal");
}

enum class FaultKind { kKill9, kStop };

struct ProcessFault {
  std::string name;
  std::string victim;
  FaultKind kind;
  double stop_wall_s = 0.0;  // kStop: how long the process stays stopped
};

/// One process fault during spot 0's SERVO: detection, hold, recovery, completion (see the file comment).
void RunProcessFault(const ProcessFault& f) {
  Rig rig(f.name, kOneSpot);
  const double watchdog_s = rig.system().sim().watchdog_s();
  const double wall_timeout_s = rig.system().sim().lockstep_wall_timeout_s();
  const double f_max = rig.system().task().f_max_n();
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));

  // Inject.
  const auto fault_wall = SteadyClock::now();
  const uint64_t fault_tick = rig.last_tick;
  if (f.kind == FaultKind::kKill9) {
    rig.Kill9(f.victim);
  } else {
    rig.Proc(f.victim).Signal(SIGSTOP);
  }

  // Detection: the sim's lockstep timeout, then the watchdog's hold.
  uint64_t hold_tick = 0;
  ASSERT_TRUE(rig.WaitUntil(
      [&] {
        for (auto it = rig.sim_status.lower_bound(fault_tick); it != rig.sim_status.end(); ++it) {
          if (it->second.holding) {
            hold_tick = it->first;
            return true;
          }
        }
        return false;
      },
      30s, "the sim's hold"));
  const SimStatusRow hold = rig.sim_status.at(hold_tick);
  EXPECT_EQ(hold.cause, msg::SIM_HOLD_LOCKSTEP_TIMEOUT) << f.name;
  EXPECT_GE(hold.lockstep_timeouts, 1u) << f.name;
  // The last command the sim applied before the hold: the newest recorded command of a tick before the hold.
  uint64_t last_cmd_tick = 0;
  for (const auto& [tick, c] : rig.commands) {
    if (tick < hold_tick) last_cmd_tick = tick;
  }
  const double last_cmd_s = static_cast<double>(last_cmd_tick) * rig.tick_s();
  const double hold_after_cmd_s = hold.hold_started_s - last_cmd_s;
  const double wall_to_hold_s = Seconds(hold.wall - fault_wall);
  // The command of tick n drives the steps after state n: the watchdog bound counts from its last step.
  EXPECT_GE(hold_after_cmd_s, watchdog_s - 1e-9) << f.name;
  EXPECT_LE(hold_after_cmd_s, watchdog_s + rig.tick_s() + 1e-9) << f.name;
  EXPECT_GE(wall_to_hold_s, wall_timeout_s - 2 * rig.tick_s()) << f.name;
  EXPECT_LE(wall_to_hold_s, wall_timeout_s + 3.0) << f.name;

  // The supervisor holds the task, naming a missing service: the victim's heartbeat stopped (heartbeat timeout,
  // then the supervisor's next step, which the stalled loop gives once the sim's wall timeout has passed).
  double supervisor_hold_wall_s = -1.0;
  if (f.victim != "supervisor") {
    const double hb_timeout_s = rig.system().task().heartbeat_timeout_s();
    EXPECT_TRUE(rig.WaitUntil(
        [&] {
          for (const auto& b : rig.supervisor) {
            if (b.wall >= fault_wall && b.state == msg::SERVICE_HOLD &&
                b.hold_reason == msg::HOLD_SERVICE_MISSING) {
              supervisor_hold_wall_s = Seconds(b.wall - fault_wall);
              return true;
            }
          }
          return false;
        },
        30s, "the supervisor's HOLD (service missing)"))
        << f.name;
    EXPECT_GE(supervisor_hold_wall_s, hb_timeout_s - 0.3) << f.name;
    EXPECT_LE(supervisor_hold_wall_s, wall_timeout_s + 3.0) << f.name;
    // ... and its log names the service whose heartbeat stopped.
    EXPECT_NE(hfv::testing::ReadFile(rig.dir() + "/supervisor.log").find("hfv-" + f.victim + ": no heartbeat for"),
              std::string::npos)
        << f.name << ": the supervisor's log does not name hfv-" << f.victim;
  }

  // Stay faulted a while (kStop: the configured stop; kill: 1.5 s) so the hold is seen to keep the arm still.
  const auto fault_for = f.kind == FaultKind::kStop ? std::chrono::duration<double>(f.stop_wall_s)
                                                    : std::chrono::duration<double>(wall_timeout_s + 1.5);
  rig.WaitUntil([&] { return SteadyClock::now() - fault_wall >= fault_for; }, 60s, "the fault's duration");
  const uint64_t recover_tick = rig.last_tick;
  const auto recover_wall = SteadyClock::now();
  if (f.kind == FaultKind::kKill9) {
    rig.Start(f.victim);
  } else {
    rig.Proc(f.victim).Signal(SIGCONT);
  }

  // Still during the hold: from 0.2 s of sim time after it began to the recovery.
  double max_speed_held = 0.0;
  size_t held_ticks = 0;
  for (auto it = rig.joints.begin(); it != rig.joints.end(); ++it) {
    const double t = static_cast<double>(it->first) * rig.tick_s();
    if (t < hold.hold_started_s + 0.2 || it->first > recover_tick) continue;
    max_speed_held = std::max(max_speed_held, it->second.max_speed);
    held_ticks++;
  }
  EXPECT_GT(held_ticks, 10u) << f.name << ": too few ticks recorded during the hold";
  EXPECT_LT(max_speed_held, kStillSpeed) << f.name << ": the arm moved during the hold";

  // Recovery: the sim leaves the hold on a command of the current tick.
  uint64_t resumed_tick = 0;
  ASSERT_TRUE(rig.WaitUntil(
      [&] {
        for (auto it = rig.sim_status.upper_bound(recover_tick); it != rig.sim_status.end(); ++it) {
          if (!it->second.holding) {
            resumed_tick = it->first;
            return true;
          }
        }
        return false;
      },
      90s, "the sim to leave its hold"));
  const double recovery_wall_s = Seconds(rig.sim_status.at(resumed_tick).wall - recover_wall);

  // A restarted controller or ik starts in hold: its first output after the restart is a hold.
  if (f.kind == FaultKind::kKill9 && (f.victim == "controller" || f.victim == "ik")) {
    const auto& statuses = f.victim == "controller" ? rig.control : rig.ik;
    const StatusRow* first = nullptr;
    uint64_t first_tick = 0;
    // Its status may be received after the sim's next status: wait for it.
    rig.WaitUntil(
        [&] {
          for (const auto& [tick, s] : statuses) {
            if (s.wall >= recover_wall) {
              first = &s;
              first_tick = tick;
              return true;
            }
          }
          return false;
        },
        10s, "a status from the restarted " + f.victim);
    ASSERT_NE(first, nullptr) << f.name << ": no status from the restarted " << f.victim;
    // The test's reader matches the restarted writer some time after that writer's first samples (VOLATILE:
    // those are never delivered to it). If the first status it got is later than the startup hold can last
    // (0.5 s), its recording cannot tell how the service started: say so instead of judging.
    const uint64_t startup_hold_ticks = static_cast<uint64_t>(0.5 / rig.tick_s()) + 1;
    if (first_tick > recover_tick + startup_hold_ticks) {
      std::printf("[%s] not judged: the first status of the restarted %s reached the test at tick %llu, %llu ticks "
                  "after the restart (tick %llu): its first statuses came before the test's reader matched\n",
                  f.name.c_str(), f.victim.c_str(), static_cast<unsigned long long>(first_tick),
                  static_cast<unsigned long long>(first_tick - recover_tick),
                  static_cast<unsigned long long>(recover_tick));
    } else {
      EXPECT_TRUE(first->holding) << f.name << ": the restarted " << f.victim << " did not start in hold (its first "
                                << "status after the restart: tick " << first_tick << ", reason " << first->reason
                                << "; the restart was at tick " << recover_tick << ")";
    }
  }
  // The first command after the recovery does not jump: it is within a tick's velocity cap of the held pose.
  for (const auto& [tick, c] : rig.commands) {
    if (tick < resumed_tick - 1 || !rig.joints.count(tick)) continue;
    double jump = 0.0;
    for (int i = 0; i < 6; ++i) jump = std::max(jump, std::abs(c.q[i] - rig.joints.at(tick).q[i]));
    std::printf("[%s] first command after recovery (tick %llu): max |q_cmd - q| = %.2e\n", f.name.c_str(),
                static_cast<unsigned long long>(tick), jump);
    EXPECT_LT(jump, 0.05) << f.name;
    break;
  }

  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  const auto end_wall = SteadyClock::now();
  rig.StopAll();

  const double peak = rig.PeakForce();
  EXPECT_LE(peak, f_max) << f.name;
  ExpectCompletedOnce(f.name, rig);
  if (f.victim == "supervisor") {
    EXPECT_GE(CountJournal(rig).resumed, 1) << f.name << ": no resume journalled";
  }

  const double fault_sim_s = static_cast<double>(fault_tick) * rig.tick_s();
  const double done_sim_s = rig.LatestTask()->header().stamp_ns() * 1e-9;
  std::printf(
      "[%s] fault at tick %llu (%.3f s sim); hold began %.3f s sim after the last applied command (tick %llu; "
      "watchdog %.3f s), seen %.2f s wall after the fault (wall timeout %.1f s); arm still during the hold (max "
      "joint speed %.1e over %zu ticks); recovery: sim left the hold %.2f s wall after the %s, at tick %llu; task "
      "DONE at %.3f s sim, %.1f s wall after the recovery; peak true force over the run %.3f N (f_max %.1f N); "
      "supervisor HOLD (service missing) %.2f s wall after the fault\n",
      f.name.c_str(), static_cast<unsigned long long>(fault_tick), fault_sim_s, hold_after_cmd_s,
      static_cast<unsigned long long>(last_cmd_tick), watchdog_s, wall_to_hold_s, wall_timeout_s, max_speed_held,
      held_ticks, recovery_wall_s, f.kind == FaultKind::kKill9 ? "restart" : "SIGCONT",
      static_cast<unsigned long long>(resumed_tick), done_sim_s, Seconds(end_wall - recover_wall), peak, f_max,
      supervisor_hold_wall_s);
}

TEST(Fault, Kill9ControllerDuringServoHoldsThenRestartCompletes) {
  RunProcessFault({"kill_controller", "controller", FaultKind::kKill9});
}

TEST(Fault, Kill9IkDuringServoHoldsThenRestartCompletes) { RunProcessFault({"kill_ik", "ik", FaultKind::kKill9}); }

TEST(Fault, Kill9SupervisorDuringServoHoldsThenResumesFromItsJournal) {
  RunProcessFault({"kill_supervisor", "supervisor", FaultKind::kKill9});
}

TEST(Fault, Kill9CameraDuringServoHoldsThenRestartCompletes) {
  RunProcessFault({"kill_camera", "camera", FaultKind::kKill9});
}

TEST(Fault, Kill9ForceDuringServoHoldsThenRestartCompletes) {
  RunProcessFault({"kill_force", "force", FaultKind::kKill9});
}

TEST(Fault, StopCameraDuringServoHoldsThenContinueCompletes) {
  RunProcessFault({"stop_camera", "camera", FaultKind::kStop, 7.0});
}

// SIGSTOP for 0.5 s, then SIGCONT, of each of the six services in turn, 0.6 s of sim time apart, from spot 0's
// SERVO on (so later stops fall in contact). In lockstep a 0.5 s pause is shorter than the wall timeout (5 s)
// and the heartbeat timeout (1 s): the whole loop waits for the stopped process and goes on; nothing may time
// out, hold or abort, and the spot completes once.
TEST(Fault, HalfSecondStopOfEachServiceIsRiddenOut) {
  Rig rig("stop_each_0_5s", kOneSpot);
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 0.3));
  std::vector<std::pair<std::string, uint64_t>> stops;
  for (const char* s : kServices) {
    if (rig.TaskEnded()) break;
    stops.emplace_back(s, rig.last_tick);
    rig.Proc(s).Signal(SIGSTOP);
    const auto stopped = SteadyClock::now();
    rig.WaitUntil([&] { return SteadyClock::now() - stopped >= 500ms; }, 5s, "0.5 s");
    rig.Proc(s).Signal(SIGCONT);
    const uint64_t from = rig.last_tick;
    ASSERT_TRUE(rig.WaitUntil(
        [&] { return rig.TaskEnded() || rig.last_tick * rig.tick_s() >= from * rig.tick_s() + 0.6; }, 30s,
        std::string("the loop to go on after hfv-") + s + "'s stop"));
  }
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();
  EXPECT_EQ(stops.size(), 6u) << "the task ended before every service was stopped once";

  uint64_t sim_holds = 0, timeouts = 0;
  for (const auto& [tick, s] : rig.sim_status) {
    sim_holds += s.holding ? 1 : 0;
    timeouts = std::max(timeouts, s.lockstep_timeouts);
  }
  EXPECT_EQ(timeouts, 0u) << "a 0.5 s stop ran into the lockstep wall timeout";
  EXPECT_EQ(sim_holds, 0u) << "the sim held";
  size_t supervisor_holds = 0;
  for (const auto& b : rig.supervisor) supervisor_holds += b.hold_reason == msg::HOLD_SERVICE_MISSING ? 1 : 0;
  EXPECT_EQ(supervisor_holds, 0u) << "the supervisor saw a service missing";
  for (const auto& [tick, t] : rig.task) {
    EXPECT_NE(t.phase(), msg::PHASE_HOLD) << "task HOLD at tick " << tick;
    EXPECT_NE(t.phase(), msg::PHASE_FAULT) << "task FAULT at tick " << tick;
  }
  const double peak = rig.PeakForce();
  EXPECT_LE(peak, rig.system().task().f_max_n());
  ExpectCompletedOnce("stop_each_0_5s", rig);
  std::string where;
  for (const auto& [s, tick] : stops) where += " " + s + "@" + std::to_string(tick);
  std::printf("[stop_each_0_5s] stopped 0.5 s each at ticks:%s; lockstep timeouts %llu, sim holds %llu; task DONE at "
              "%.3f s sim; peak true force %.3f N\n",
              where.c_str(), static_cast<unsigned long long>(timeouts), static_cast<unsigned long long>(sim_holds),
              rig.LatestTask()->header().stamp_ns() * 1e-9, peak);
}

// hfv-sim killed (-9) during spot 0's SERVO, not restarted at first. Without the sim no tick comes and no sim
// time passes, so the supervisor judges by wall time: it holds the task (HOLD_SERVICE_MISSING) once the sim's
// heartbeat is missing (task.heartbeat_timeout_s, 1 s), and enters FAULT once the clock has been gone for
// task.hold_fault_s (4 s here) of wall time: the clean end the issue asks for where no recovery is possible (the
// simulated world, arm and skin, died with the process). Every other service keeps running. A sim then restarted
// by the process manager starts a new world at tick 0: the supervisor stays in FAULT (it names the restart), so
// the new arm is only ever held: it does not move. Every service exits 0 on SIGTERM.
TEST(Fault, Kill9SimHoldsThenFaultsAndARestartedSimIsOnlyHeld) {
  Rig rig("kill_sim", "task { spots_to_visit: 1 hold_fault_s: 4 }\nsim { lockstep_wall_timeout_s: 5 }\n");
  const double hb_timeout_s = rig.system().task().heartbeat_timeout_s();
  const double fault_s = rig.system().task().hold_fault_s();
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));
  const uint64_t fault_tick = rig.last_tick;
  const auto fault_wall = SteadyClock::now();
  rig.Kill9("sim");
  auto beat_after = [&](uint32_t state, double* at_s) {
    return rig.WaitUntil(
        [&] {
          for (const auto& b : rig.supervisor) {
            if (b.wall >= fault_wall && b.state == state &&
                (state != msg::SERVICE_HOLD || b.hold_reason == msg::HOLD_SERVICE_MISSING)) {
              *at_s = Seconds(b.wall - fault_wall);
              return true;
            }
          }
          return false;
        },
        30s, state == msg::SERVICE_HOLD ? "the supervisor's HOLD (service missing)" : "the supervisor's FAULT");
  };
  double hold_s = -1.0, fault_at_s = -1.0;
  ASSERT_TRUE(beat_after(msg::SERVICE_HOLD, &hold_s));
  ASSERT_TRUE(beat_after(msg::SERVICE_FAULT, &fault_at_s));
  EXPECT_GE(hold_s, hb_timeout_s - 0.3);
  EXPECT_LE(hold_s, hb_timeout_s + 1.5);
  // hold_fault_s counts from the last clock tick, at most a tick's wall time before the kill.
  EXPECT_GE(fault_at_s, fault_s - 0.5);
  EXPECT_LE(fault_at_s, fault_s + 1.5);
  for (const char* s : {"camera", "force", "controller", "ik", "supervisor"}) {
    EXPECT_EQ(rig.Proc(s).Wait(std::chrono::milliseconds(0)), -1) << "hfv-" << s << " exited after the sim was killed";
  }
  const double peak_before = rig.PeakForce();

  // The restarted sim: a new world at tick 0; the task stays FAULT and the arm stays where the new sim put it.
  const auto restart_wall = SteadyClock::now();
  rig.Start("sim");
  size_t ticks_after = 0;
  ASSERT_TRUE(rig.WaitUntil(
      [&] {
        ticks_after = 0;
        for (const auto& [tick, j] : rig.joints) ticks_after += j.wall >= restart_wall;
        return ticks_after >= 30;
      },
      60s, "30 joint states from the restarted sim"));
  double max_speed = 0.0;
  for (const auto& [tick, j] : rig.joints) {
    if (j.wall >= restart_wall) max_speed = std::max(max_speed, j.max_speed);
  }
  EXPECT_LT(max_speed, kStillSpeed) << "the restarted sim's arm moved";
  ASSERT_FALSE(rig.supervisor.empty());
  EXPECT_EQ(rig.supervisor.back().state, msg::SERVICE_FAULT) << "the supervisor left FAULT after the sim's restart";
  ASSERT_NE(rig.LatestTask(), nullptr);
  EXPECT_EQ(rig.LatestTask()->phase(), msg::PHASE_FAULT);
  EXPECT_EQ(rig.LatestTask()->done_count(), 0u);
  EXPECT_LE(peak_before, rig.system().task().f_max_n());
  rig.StopAll();
  std::printf("[kill_sim] killed at tick %llu; supervisor HOLD (service missing) %.2f s and FAULT %.2f s wall after "
              "the kill (heartbeat timeout %.1f s, hold_fault_s %.1f s); the restarted sim ran %zu ticks, arm max "
              "joint speed %.1e, task still FAULT\n",
              static_cast<unsigned long long>(fault_tick), hold_s, fault_at_s, hb_timeout_s, fault_s, ticks_after,
              max_speed);
}

// hfv-sim stopped (SIGSTOP) for 2.5 s during spot 0's SERVO, then continued: longer than the heartbeat timeout
// (1 s), shorter than the participant lease (3 s). While it is stopped no tick comes: the supervisor holds the
// task once the sim's heartbeat is missing (wall time). After SIGCONT the loop goes on from the tick it was in;
// the hold ends the attempt (retract, home, a new approach) and the spot is stitched once. (A stop longer than the
// lease is not in the suite: in 2 of 6 runs with 7 s one of the sim's streams never reached its reader again,
// docs/FAULTS.md, Open.)
TEST(Fault, StopSimTwoAndAHalfSecondsHoldsThenContinueCompletes) {
  Rig rig("stop_sim", kOneSpot);
  const double hb_timeout_s = rig.system().task().heartbeat_timeout_s();
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));
  const uint64_t fault_tick = rig.last_tick;
  const auto fault_wall = SteadyClock::now();
  rig.Proc("sim").Signal(SIGSTOP);
  double hold_s = -1.0;
  EXPECT_TRUE(rig.WaitUntil(
      [&] {
        for (const auto& b : rig.supervisor) {
          if (b.wall >= fault_wall && b.state == msg::SERVICE_HOLD && b.hold_reason == msg::HOLD_SERVICE_MISSING) {
            hold_s = Seconds(b.wall - fault_wall);
            return true;
          }
        }
        return false;
      },
      30s, "the supervisor's HOLD (service missing)"));
  EXPECT_GE(hold_s, hb_timeout_s - 0.3);
  EXPECT_LE(hold_s, hb_timeout_s + 1.5);
  rig.WaitUntil([&] { return SteadyClock::now() - fault_wall >= 2500ms; }, 30s, "the stop's duration");
  const uint64_t stopped_at = rig.last_tick;
  rig.Proc("sim").Signal(SIGCONT);
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();
  EXPECT_LE(stopped_at, fault_tick + 2) << "ticks went on while the sim was stopped";
  EXPECT_LE(rig.PeakForce(), rig.system().task().f_max_n());
  ExpectCompletedOnce("stop_sim", rig);
  ASSERT_NE(rig.LatestTask(), nullptr);
  EXPECT_EQ(rig.LatestTask()->attempts()[0], 2u) << "the hold should have ended the first attempt";
  const auto aborts = CountJournal(rig).aborts;
  EXPECT_EQ(aborts.count(hfv::journal::HOLD_INTERRUPTED) ? aborts.at(hfv::journal::HOLD_INTERRUPTED) : 0, 1);
  std::printf("[stop_sim] stopped at tick %llu for 2.5 s; supervisor HOLD (service missing) %.2f s wall after the "
              "stop (heartbeat timeout %.1f s); task DONE at %.3f s sim, spot 0 attempts %u, peak true force %.3f N\n",
              static_cast<unsigned long long>(fault_tick), hold_s, hb_timeout_s,
              rig.LatestTask()->header().stamp_ns() * 1e-9, rig.LatestTask()->attempts()[0], rig.PeakForce());
}

// The process faults in realtime (free-running clock, wall-clock deadlines): in one run of the one-spot scene,
// hfv-ik is killed (-9) during SERVO and restarted, then, in the next SERVO, hfv-camera is stopped for 2 s and
// continued. Realtime times vary with the machine's load, so only the safety invariants are asserted: the sim
// holds after each fault (no joint command for sim.watchdog_s), the arm is still from 0.2 s after the hold began
// until the recovery, the true force never exceeds task.f_max_n, and the spot is stitched exactly once.
TEST(Fault, RealtimeKill9IkAndStopCameraKeepTheSafetyInvariants) {
  // Each fault ends an attempt, and so may the machine's load: an unhealthy wrench (e.g. stale, a raw wrench more
  // than force_sensor.stale_timeout_s late from a descheduled sim) makes the supervisor hold, as it should. Five
  // retries leave room for both faults, two such holds and an attempt that finishes the spot.
  Rig rig("realtime_kill_stop", "task { spots_to_visit: 1 max_retries: 5 }\nsim { lockstep_wall_timeout_s: 5 }\n",
          "realtime");
  const double f_max = rig.system().task().f_max_n();
  rig.StartAll();
  // One fault: inject, wait for the sim's hold, hold for `held`, recover; returns the arm's largest joint speed
  // over the hold from 0.2 s of sim time after it began.
  auto fault = [&](const std::string& what, const std::function<void()>& inject, const std::function<void()>& recover,
                   std::chrono::milliseconds held) {
    const uint64_t from = rig.last_tick;
    inject();
    double hold_started_s = -1.0;
    EXPECT_TRUE(rig.WaitUntil(
        [&] {
          for (auto it = rig.sim_status.upper_bound(from); it != rig.sim_status.end(); ++it) {
            if (it->second.holding) {
              hold_started_s = it->second.hold_started_s;
              return true;
            }
          }
          return false;
        },
        30s, "the sim's hold after " + what))
        << what;
    const auto held_since = SteadyClock::now();
    rig.WaitUntil([&] { return SteadyClock::now() - held_since >= held; }, 30s, what + " held");
    const uint64_t until = rig.last_tick;
    recover();
    double max_speed = 0.0;
    size_t ticks = 0;
    for (const auto& [tick, j] : rig.joints) {
      if (tick <= from || tick > until || tick * rig.tick_s() < hold_started_s + 0.2) continue;
      max_speed = std::max(max_speed, j.max_speed);
      ticks++;
    }
    EXPECT_GT(ticks, 10u) << what << ": too few ticks recorded during the hold";
    EXPECT_LT(max_speed, kStillSpeed) << what << ": the arm moved during the hold";
    std::printf("[realtime_kill_stop] %s: sim hold from %.3f s sim, arm max joint speed %.1e over %zu held ticks\n",
                what.c_str(), hold_started_s, max_speed, ticks);
  };
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));
  fault("kill -9 hfv-ik", [&] { rig.Kill9("ik"); }, [&] { rig.Start("ik"); }, 1500ms);
  // The next SERVO (the hold ended the attempt): stop the camera in it.
  ASSERT_TRUE(rig.WaitUntil(
      [&] {
        const msg::TaskState* t = rig.LatestTask();
        return rig.TaskEnded() || (t != nullptr && t->phase() == msg::PHASE_SERVO && t->attempts()[0] >= 2);
      },
      120s, "spot 0's next SERVO"));
  if (!rig.TaskEnded()) {
    fault("SIGSTOP hfv-camera 2 s", [&] { rig.Proc("camera").Signal(SIGSTOP); },
          [&] { rig.Proc("camera").Signal(SIGCONT); }, 2000ms);
  } else {
    ADD_FAILURE() << "the task ended before the camera was stopped";
  }
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();
  const double peak = rig.PeakForce();
  EXPECT_LE(peak, f_max);
  ExpectCompletedOnce("realtime_kill_stop", rig);
  uint32_t flags_seen = 0;
  size_t unhealthy_ticks = 0;
  for (const auto& [tick, flags] : rig.force_health) {
    if (tick < 60) continue;  // before the first tare: not tared
    flags_seen |= flags;
    unhealthy_ticks += flags != 0 ? 1 : 0;
  }
  std::printf("[realtime_kill_stop] task DONE, spot 0 attempts %u, aborted: %s; wrench unhealthy on %zu ticks (health "
              "flags seen 0x%x); peak true force %.3f N (f_max %.1f N)\n",
              rig.LatestTask()->attempts()[0], CountJournal(rig).AbortText().c_str(), unhealthy_ticks, flags_seen,
              peak, f_max);
}

// Force sensor faults injected into hfv-force's readings (force_sensor.inject_fault, sim time): NaN, stuck,
// spikes and saturation, one run each with one window during spot 0 (NaN and stuck while approaching, spike and
// saturation in contact). Each must be flagged in the filtered wrench's health and make the controller hold
// (HOLD_FORCE_UNHEALTHY) within the window; the hold ends the attempt (the task goes back through RETRACT and HOME:
// motion never resumes mid-approach), and the spot must still complete once, on its second attempt. One run per
// window because each hold changes the rest of the run's timeline.
TEST(Fault, ForceSensorNanStuckSpikeSaturationHoldThenRecover) {
  struct Window {
    const char* kind;
    double start_s, duration_s;
    uint32_t flag;
  };
  const Window windows[] = {{"SENSOR_NAN", 1.5, 0.2, msg::kForceHealthNaN},
                            {"SENSOR_STUCK", 2.5, 0.2, msg::kForceHealthStuck},
                            {"SENSOR_SPIKE", 4.6, 0.1, msg::kForceHealthSpike},
                            {"SENSOR_SATURATE", 5.5, 0.1, msg::kForceHealthSaturated}};
  for (const auto& w : windows) {
    const std::string overlay = kOneSpot + kToldPlateHeight + "force_sensor {\n  inject_fault { kind: " + std::string(w.kind) +
                                " start_s: " + std::to_string(w.start_s) + " duration_s: " +
                                std::to_string(w.duration_s) +
                                (std::string(w.kind) == "SENSOR_SPIKE" ? " spike_n: 2" : "") + " }\n}\n";
    std::string name = std::string("force_") + w.kind;
    std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
    Rig rig(name, overlay);
    rig.StartAll();
    ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end")) << w.kind;
    rig.StopAll();
    const auto first = static_cast<uint64_t>(std::ceil(w.start_s / rig.tick_s() - 1e-9));
    const auto last = static_cast<uint64_t>(std::floor((w.start_s + w.duration_s) / rig.tick_s())) + 1;
    bool flagged = false, held = false;
    uint64_t flagged_at = 0, held_at = 0;
    for (uint64_t t = first; t <= last; ++t) {
      auto h = rig.force_health.find(t);
      if (!flagged && h != rig.force_health.end() && (h->second & w.flag) != 0) {
        flagged = true;
        flagged_at = t;
      }
      auto c = rig.control.find(t);
      if (!held && c != rig.control.end() && c->second.holding && c->second.reason == msg::HOLD_FORCE_UNHEALTHY) {
        held = true;
        held_at = t;
      }
    }
    EXPECT_TRUE(flagged) << w.kind << ": health flag " << w.flag << " not set in ticks " << first << ".." << last;
    EXPECT_TRUE(held) << w.kind << ": the controller did not hold (force unhealthy) in ticks " << first << ".."
                      << last;
    const double peak = rig.PeakForce();
    EXPECT_LE(peak, rig.system().task().f_max_n()) << w.kind;
    ExpectCompletedOnce(name, rig);
    ASSERT_NE(rig.LatestTask(), nullptr);
    EXPECT_EQ(rig.LatestTask()->attempts()[0], 2u) << w.kind << ": the hold should have ended the first attempt";
    // One abort ended the first attempt: the hold's, or the supervisor's force check on the faulty reading
    // (FORCE_LIMIT / FORCE_PREDICTED), whichever came first.
    const hfv::testing::JournalCounts journal = CountJournal(rig);
    const std::string reasons = journal.AbortText();
    int aborts = 0;
    for (const auto& [reason, count] : journal.aborts) {
      aborts += count;
      EXPECT_TRUE(reason == hfv::journal::HOLD_INTERRUPTED || reason == hfv::journal::FORCE_LIMIT ||
                  reason == hfv::journal::FORCE_PREDICTED)
          << w.kind << ": abort reason " << reason;
    }
    EXPECT_EQ(aborts, 1) << w.kind << ": aborts " << reasons;
    std::printf("[force_faults] %s at %.2f s for %.2f s (ticks %llu..%llu): flagged at tick %llu, controller "
                "held at tick %llu; aborted: %s; task DONE at %.3f s sim, spot 0 attempts %u; peak true force "
                "%.3f N\n",
                w.kind, w.start_s, w.duration_s, static_cast<unsigned long long>(first),
                static_cast<unsigned long long>(last), static_cast<unsigned long long>(flagged_at),
                static_cast<unsigned long long>(held_at), reasons.c_str(),
                rig.LatestTask()->header().stamp_ns() * 1e-9, rig.LatestTask()->attempts()[0], peak);
  }
}

// Camera occlusion (docs/FAULTS.md): hfv-sim leaves end-effector landmarks out of its rendered image in configured
// windows of sim time (sim.inject_occlusion): first one landmark for 0.5 s while spot 0 is approached (SERVO, out
// of contact), then all four for 1.5 s while the tool is on the skin (CONTACT_DWELL, in contact). From the recording:
// - one landmark hidden: hfv-camera tracks the plate through it (three blobs and the previous pose,
//   vision/extractor.hpp): every frame of the window valid with 3 landmarks found; the controller never holds and
//   the task never leaves SERVO;
// - all four hidden: every frame invalid with 0 found; hfv-controller holds (HOLD_FEATURES_INVALID) on the first
//   occluded tick, the tick of the image (bound: 0 ticks); the supervisor holds the task (PHASE_HOLD) by the next
//   tick (it reads control status n-1); the arm is still from 0.2 s into the hold until the task leaves it and
//   the true force stays within kHeldForceBandN of its value at the start of the window (held in place); the hold
//   ends the attempt (spot_aborted HOLD_INTERRUPTED in the journal): the task leaves HOLD for RETRACT, never
//   back into the interrupted approach;
// - after each window the features are valid again at once; the true force never exceeds f_max,
//   and the spot completes once (none stitched twice), on its second attempt.
struct OcclusionWindow {
  const char* name;
  double start_s, duration_s;
  std::vector<int> landmarks;
};

TEST(Fault, CameraOcclusionOfOneAndOfAllLandmarksHoldsThenRecovers) {
  const OcclusionWindow one{"one landmark (2), approaching", kOcclusionOneStartS, 0.5, {2}};
  const OcclusionWindow all{"all four, in contact", kOcclusionAllStartS, 1.5, {0, 1, 2, 3}};
  std::string overlay = "task { spots_to_visit: 1 }\nsim {\n  lockstep_wall_timeout_s: 5\n";
  for (const OcclusionWindow* w : {&one, &all}) {
    overlay += "  inject_occlusion { start_s: " + std::to_string(w->start_s) + " duration_s: " +
               std::to_string(w->duration_s) + " landmark: [";
    for (size_t i = 0; i < w->landmarks.size(); ++i) overlay += (i ? ", " : "") + std::to_string(w->landmarks[i]);
    overlay += "] }\n";
  }
  overlay += "}\n" + kToldPlateHeight;
  Rig rig("occlusion", overlay);
  rig.StartAll();
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();
  const double tick_s = rig.tick_s();
  const double f_max = rig.system().task().f_max_n();
  std::printf("[occlusion] recorded %zu features (ticks %llu..%llu), %zu truths, %zu control statuses\n",
              rig.features.size(), rig.features.empty() ? 0ull : static_cast<unsigned long long>(rig.features.begin()->first),
              rig.features.empty() ? 0ull : static_cast<unsigned long long>(rig.features.rbegin()->first),
              rig.truth.size(), rig.control.size());

  // The phase of the task at each tick (the latest task state at or before it).
  auto phase_at = [&](uint64_t tick) -> uint32_t {
    auto it = rig.task.upper_bound(tick);
    if (it == rig.task.begin()) return msg::PHASE_INIT;
    return std::prev(it)->second.phase();
  };
  // Image n (state n, sim time n * tick) is occluded when start <= n * tick < start + duration.
  auto window_ticks = [&](const OcclusionWindow& w) {
    const auto first = static_cast<uint64_t>(std::ceil(w.start_s / tick_s - 1e-9));
    const auto last = static_cast<uint64_t>(std::ceil((w.start_s + w.duration_s) / tick_s - 1e-9)) - 1;
    return std::make_pair(first, last);
  };
  // Per window: frames recorded, frames valid, most landmarks found; valid again right after it.
  struct Seen {
    size_t frames = 0, valid = 0;
    uint32_t max_found = 0;
  };
  auto camera_in = [&](const OcclusionWindow& w) {
    const auto [first, last] = window_ticks(w);
    Seen c;
    for (uint64_t t = first; t <= last; ++t) {
      auto f = rig.features.find(t);
      if (f == rig.features.end()) continue;
      c.frames++;
      if (f->second.valid) c.valid++;
      c.max_found = std::max(c.max_found, f->second.points_found);
    }
    EXPECT_GT(c.frames, (last - first) * 9 / 10) << w.name << ": frames of the window missing from the recording";
    EXPECT_LE(c.max_found, 4u - w.landmarks.size()) << w.name << ": more landmarks found than are visible";
    EXPECT_TRUE(rig.features.count(last + 1) && rig.features.at(last + 1).valid)
        << w.name << ": features not valid right after the window";
    const uint32_t phase_before = phase_at(first - 1);
    EXPECT_TRUE(phase_before == msg::PHASE_SERVO || phase_before == msg::PHASE_CONTACT_DWELL)
        << w.name << ": the window does not fall into spot 0's servo (phase " << phase_before << ")";
    return c;
  };

  {  // One landmark hidden: tracked, no hold.
    const auto [first, last] = window_ticks(one);
    const Seen c = camera_in(one);
    EXPECT_EQ(c.valid, c.frames) << one.name << ": a frame with one landmark hidden was not tracked";
    EXPECT_EQ(c.max_found, 3u) << one.name;
    size_t held = 0, task_held = 0;
    for (uint64_t t = first; t <= last + 1; ++t) {
      auto ctl = rig.control.find(t);
      if (ctl != rig.control.end() && ctl->second.holding) held++;
      if (phase_at(t) != msg::PHASE_SERVO) task_held++;
    }
    EXPECT_EQ(held, 0u) << one.name << ": the controller held";
    EXPECT_EQ(task_held, 0u) << one.name << ": the task left SERVO";
    std::printf("[occlusion] %s: images of ticks %llu..%llu (%.3f-%.3f s): camera %zu of %zu frames valid "
                "(tracked), at most %u landmarks found; controller holds %zu, task out of SERVO %zu ticks\n",
                one.name, static_cast<unsigned long long>(first), static_cast<unsigned long long>(last),
                first * tick_s, last * tick_s, c.valid, c.frames, c.max_found, held, task_held);
  }
  {  // All four hidden: hold, then the attempt ends through RETRACT.
    const auto [first, last] = window_ticks(all);
    const Seen c = camera_in(all);
    EXPECT_EQ(c.valid, 0u) << all.name << ": an occluded frame was marked valid";
    ASSERT_TRUE(rig.truth.count(first));
    EXPECT_GT(rig.truth.at(first).peak_force_n, 0.1 * rig.system().task().f_d_n()) << all.name << ": not in contact";
    ASSERT_TRUE(rig.control.count(first)) << all.name;
    EXPECT_TRUE(rig.control.at(first).holding) << all.name;
    EXPECT_EQ(rig.control.at(first).reason, msg::HOLD_FEATURES_INVALID) << all.name;
    EXPECT_FALSE(rig.control.count(first - 1) && rig.control.at(first - 1).holding)
        << all.name << ": the controller was already holding before the window";
    uint64_t task_hold_tick = 0, hold_end_tick = 0;
    for (uint64_t t = first; t <= last + 1; ++t) {
      if (phase_at(t) == msg::PHASE_HOLD) {
        task_hold_tick = t;
        break;
      }
    }
    ASSERT_NE(task_hold_tick, 0u) << all.name << ": the task never held";
    EXPECT_LE(task_hold_tick, first + 1) << all.name;
    for (uint64_t t = task_hold_tick; t <= rig.last_tick; ++t) {
      if (phase_at(t) != msg::PHASE_HOLD) {
        hold_end_tick = t;
        break;
      }
    }
    ASSERT_NE(hold_end_tick, 0u) << all.name << ": the task never left the hold";
    EXPECT_EQ(phase_at(hold_end_tick), msg::PHASE_RETRACT) << all.name << ": the hold did not end in RETRACT";
    // Still and in place from 0.2 s into the hold until the task leaves it (the retract then lifts the tool).
    double max_speed = 0.0;
    const double f_start = rig.truth.at(first).peak_force_n;
    double f_lo = f_start, f_hi = f_start;
    for (uint64_t t = first; t < hold_end_tick; ++t) {
      if (static_cast<double>(t - first) * tick_s >= 0.2 && rig.joints.count(t)) {
        max_speed = std::max(max_speed, rig.joints.at(t).max_speed);
      }
      if (rig.truth.count(t)) {
        f_lo = std::min(f_lo, rig.truth.at(t).min_force_n);
        f_hi = std::max(f_hi, rig.truth.at(t).peak_force_n);
      }
    }
    EXPECT_LT(max_speed, kStillSpeed) << all.name << ": the arm moved during the hold";
    EXPECT_LE(f_hi, f_start + kHeldForceBandN) << all.name;
    EXPECT_GE(f_lo, f_start - kHeldForceBandN) << all.name;
    // The journal: the attempt was aborted for the hold.
    const auto aborts = CountJournal(rig).aborts;
    const int interrupted = aborts.count(hfv::journal::HOLD_INTERRUPTED) ? aborts.at(hfv::journal::HOLD_INTERRUPTED) : 0;
    EXPECT_EQ(interrupted, 1) << all.name << ": spot_aborted HOLD_INTERRUPTED records";
    std::printf("[occlusion] %s: images of ticks %llu..%llu (%.3f-%.3f s): camera %zu of %zu frames invalid, at "
                "most %u landmarks found; controller held from tick %llu (reason %u); task HOLD at tick %llu, "
                "RETRACT at tick %llu (%.2f s later; %d HOLD_INTERRUPTED abort); max joint speed in the hold %.1e; "
                "true force %.3f N at the start, %.3f-%.3f N while held\n",
                all.name, static_cast<unsigned long long>(first), static_cast<unsigned long long>(last),
                first * tick_s, last * tick_s, c.frames - c.valid, c.frames, c.max_found,
                static_cast<unsigned long long>(first), rig.control.at(first).reason,
                static_cast<unsigned long long>(task_hold_tick), static_cast<unsigned long long>(hold_end_tick),
                (hold_end_tick - task_hold_tick) * tick_s, interrupted, max_speed, f_start, f_lo, f_hi);
  }
  const double peak = rig.PeakForce();
  EXPECT_LE(peak, f_max);
  ExpectCompletedOnce("occlusion", rig);
  ASSERT_NE(rig.LatestTask(), nullptr);
  EXPECT_EQ(rig.LatestTask()->attempts()[0], 2u);
  std::string timeline;
  uint32_t prev = 999;
  for (const auto& [tick, t] : rig.task) {
    if (t.phase() != prev) timeline += " " + std::to_string(t.phase()) + "@" + std::to_string(tick);
    prev = t.phase();
  }
  std::printf("[occlusion] task DONE at %.3f s sim, spot 0 attempts %u, peak true force %.3f N, %llu commands "
              "force-limited; phases (phase@tick):%s\n",
              rig.LatestTask()->header().stamp_ns() * 1e-9, rig.LatestTask()->attempts()[0], peak,
              static_cast<unsigned long long>(rig.ForceLimited()), timeline.c_str());
}

// The moving endoscope's faults (docs/FAULTS.md): a short scene with the view law on (wide_line_9, its first two
// spots: the camera starts aimed between home and them, so hfv-ecm must move it to finish), the loop plus hfv-ecm
// and the judge (hfv-evaluate, from ground truth). The fault falls into spot 0's SERVO, 1 s in. (The Rig adds hfv-ecm
// to the services because the scene enables the view law, as deploy/up does.)
const std::string kEcmScene = "configs/scenarios/wide_line_9.pbtxt";
std::string EcmOverlay() {
  return hfv::testing::ReadFile(kEcmScene) + "\ntask { spots_to_visit: 2 }\nsim { lockstep_wall_timeout_s: 5 }\n";
}


/// The judge's verdict on a finished run: hfv-evaluate ended by itself (0: every spot met the bar), its
/// summary.json says every visited spot was sutured and met the bar, and every tick was judged.
void ExpectJudgedAtTheBar(const std::string& name, const hfv::testing::Loop& rig) {
  EXPECT_EQ(rig.JudgeExit(), 0) << name << ": hfv-evaluate (log " << rig.dir() << "/evaluate.log)";
  hfv::report::RunSummary summary;
  const std::string json = hfv::testing::ReadFile(rig.dir() + "/summary.json");
  ASSERT_TRUE(!json.empty() && google::protobuf::util::JsonStringToMessage(json, &summary).ok())
      << name << ": no readable summary.json in " << rig.dir();
  const uint32_t visit = rig.system().task().spots_to_visit();
  EXPECT_EQ(summary.spots_sutured(), visit) << name;
  EXPECT_EQ(summary.spots_meeting_bar(), visit) << name;
  EXPECT_TRUE(summary.all_met_bar()) << name;
  EXPECT_EQ(summary.ticks_judged(), summary.ticks_total()) << name;
  for (const auto& spot : summary.spots()) {
    std::string failed;
    for (const auto& f : spot.failed_bounds()) failed += " " + f;
    EXPECT_TRUE(spot.meets_bar()) << name << ": a spot misses the bar:" << failed;
  }
  std::printf("[%s] judged from ground truth: %u of %u spots sutured, %u meet the bar; %llu of %llu ticks judged\n",
              name.c_str(), summary.spots_sutured(), summary.spots_total(), summary.spots_meeting_bar(),
              static_cast<unsigned long long>(summary.ticks_judged()),
              static_cast<unsigned long long>(summary.ticks_total()));
}

/// The PSM side of a window of ticks [from, to]: invalid feature frames, controller holds for invalid features,
/// task HOLD ticks, and the arm's largest joint speed.
struct PsmWindow {
  size_t frames = 0, invalid = 0, feature_holds = 0, task_holds = 0;
  double max_speed = 0.0;
};
PsmWindow PsmDuring(const hfv::testing::Loop& rig, uint64_t from, uint64_t to) {
  PsmWindow w;
  for (auto it = rig.features.lower_bound(from); it != rig.features.end() && it->first <= to; ++it) {
    w.frames++;
    w.invalid += it->second.valid ? 0 : 1;
  }
  for (auto it = rig.control.lower_bound(from); it != rig.control.end() && it->first <= to; ++it) {
    w.feature_holds += it->second.holding && it->second.reason == msg::HOLD_FEATURES_INVALID ? 1 : 0;
  }
  for (auto it = rig.task.lower_bound(from); it != rig.task.end() && it->first <= to; ++it) {
    w.task_holds += it->second.phase() == msg::PHASE_HOLD ? 1 : 0;
  }
  for (auto it = rig.joints.lower_bound(from); it != rig.joints.end() && it->first <= to; ++it) {
    w.max_speed = std::max(w.max_speed, it->second.max_speed);
  }
  return w;
}

bool SameEcmPose(const JsRow& a, const JsRow& b) {
  for (int i = 0; i < 4; ++i) {
    if (a.q[i] != b.q[i]) return false;
  }
  return true;
}

// kill -9 of hfv-ecm during spot 0's SERVO, restarted once the loop has gone on without it for 0.5 s of sim time.
// From the recording:
// - the ECM stands exactly still from sim.watchdog_s of sim time after the last command the first hfv-ecm sent
//   (the sim's ECM watchdog, counted from the command's tick's end) until the restarted hfv-ecm moves it, which it
//   does only after its rejoin hold (0.5 s of sim time of hold commands from its first command on); the sim's exit
//   line counts an ECM watchdog hold;
// - the PSM task meanwhile: if the camera lost the tool's features, the controller and the task held; if not, the
//   task went on (the arm moved, no feature hold): which one happened is printed;
// - after the restart the ECM moves on, the task completes (every spot stitched once) and the judge finds every
//   spot at the bar from ground truth.
TEST(Fault, Kill9EcmDuringServoHoldsTheEcmThenARestartMovesItAndTheTaskCompletes) {
  const std::string name = "kill_ecm";
  Rig rig(name, EcmOverlay(), "lockstep", true);
  ASSERT_TRUE(rig.system().ecm_view().enabled());
  ASSERT_EQ(rig.Services().back(), "ecm") << "the loop does not run hfv-ecm for a scene with the view law on";
  const double watchdog_s = rig.system().sim().watchdog_s();
  const double tick_s = rig.tick_s();
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));
  ASSERT_FALSE(rig.ecm_commands.empty()) << "no ECM/servo_jp recorded: is hfv-ecm running?";
  const uint64_t kill_tick = rig.last_tick;
  rig.Kill9("ecm");
  // What the killed process sent is in the recording once its last samples have arrived: every command received
  // before the restart is the first hfv-ecm's.
  std::this_thread::sleep_for(100ms);
  rig.Poll();
  // The sim goes on without ECM commands (once its ECM wait has timed out, or the dead writer's lease has ended)
  // for 0.5 s of sim time, well over the ECM's watchdog, before the restart (its discovery adds more).
  const uint64_t unwatched_ticks = static_cast<uint64_t>(std::ceil(0.5 / tick_s));
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.last_tick >= kill_tick + unwatched_ticks; }, 30s,
                            "the loop to go on without hfv-ecm"));
  const uint64_t restart_tick = rig.last_tick;
  const auto restart_wall = SteadyClock::now();
  rig.Start("ecm");

  // The restarted hfv-ecm's first command, then its first move (an ECM/measured_js that differs from the last).
  // Until that command the loop is slowed to a few ticks a second of wall time: hfv-ik is stopped for 0.5 s at a
  // time (less than the sim's wall timeout and the participant lease, so the sim just waits for the PSM's command),
  // so that the spots are not run through with a still endoscope while the new process is being discovered (that
  // takes a wall time the test does not control).
  uint64_t first_after = 0;
  const auto restarted_commands = [&] {
    for (const auto& [tick, c] : rig.ecm_commands) {
      if (c.wall >= restart_wall) {
        first_after = tick;
        return true;
      }
    }
    return false;
  };
  {
    struct Continue {  // hfv-ik runs again however this block is left
      Rig& rig;
      ~Continue() { rig.Proc("ik").Signal(SIGCONT); }
    } guard{rig};
    const auto give_up = SteadyClock::now() + 60s;
    while (!restarted_commands() && SteadyClock::now() < give_up) {
      rig.Proc("ik").Signal(SIGSTOP);
      std::this_thread::sleep_for(500ms);
      rig.Proc("ik").Signal(SIGCONT);
      std::this_thread::sleep_for(10ms);
      rig.Poll();
    }
  }
  ASSERT_TRUE(rig.WaitUntil(restarted_commands, 10s, "a command of the restarted hfv-ecm"));
  const auto first_after_wall = rig.ecm_commands.at(first_after).wall;
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();

  // The last command of the first hfv-ecm: the newest tick received before the restart.
  uint64_t last_before = 0;
  for (const auto& [tick, c] : rig.ecm_commands) {
    if (c.wall < restart_wall) last_before = std::max(last_before, tick);
  }
  ASSERT_GT(last_before, 0u) << "no ECM command before the kill";
  // Command n moves the ECM over the steps after state n; the watchdog holds sim.watchdog_s after its last step.
  const uint64_t held_from = last_before + 1 + static_cast<uint64_t>(std::ceil(watchdog_s / tick_s - 1e-9));
  ASSERT_TRUE(rig.ecm_joints.count(held_from)) << "ECM/measured_js of tick " << held_from << " not recorded";
  const JsRow& held = rig.ecm_joints.at(held_from);
  uint64_t moved_at = 0;  // the first tick after held_from whose ECM pose differs from the held one
  size_t held_ticks = 0;
  for (auto it = rig.ecm_joints.upper_bound(held_from); it != rig.ecm_joints.end(); ++it) {
    if (!SameEcmPose(it->second, held)) {
      moved_at = it->first;
      break;
    }
    held_ticks++;
  }
  ASSERT_GT(moved_at, 0u) << "the ECM never moved after the restart";
  // The move is the restarted hfv-ecm's, after its rejoin hold: its log names the tick it joined at and the hold's
  // length (its first commands can precede the test reader's match with the new writer); command n is ECM/measured_js
  // n + 1.
  const std::string ecm_log = hfv::testing::ReadFile(rig.dir() + "/ecm.log");
  const size_t joined = ecm_log.find("joined a running loop");
  ASSERT_NE(joined, std::string::npos) << "the restarted hfv-ecm did not rejoin:\n" << ecm_log;
  const size_t line = ecm_log.rfind('\n', joined) + 1;  // npos + 1 = 0: the first line
  unsigned long long join_tick = 0, rejoin_ticks = 0;
  ASSERT_EQ(std::sscanf(ecm_log.c_str() + ecm_log.find("tick ", line),
                        "tick %llu: joined a running loop, holding the ECM for %llu ticks", &join_tick, &rejoin_ticks),
            2)
      << ecm_log.substr(line, 200);
  EXPECT_GT(join_tick, last_before) << "the restarted hfv-ecm joined at a tick the first one had commanded";
  EXPECT_GE(moved_at, join_tick + rejoin_ticks + 1) << "the ECM moved before the restarted hfv-ecm's rejoin hold ended";
  EXPECT_GE(held_ticks, static_cast<size_t>((moved_at - held_from - 1) * 9 / 10))
      << "ECM/measured_js of the hold missing from the recording";
  // It goes on moving: the endoscope travels on after the restart (the scene needs it to).
  double travel = 0.0;
  const JsRow& last = rig.ecm_joints.rbegin()->second;
  for (int i = 0; i < 2; ++i) travel = std::max(travel, std::abs(last.q[i] - held.q[i]));
  EXPECT_GT(travel, 0.01) << "the restarted hfv-ecm hardly moved the ECM (yaw/pitch, rad)";

  // The PSM task over the ECM's hold.
  const PsmWindow psm = PsmDuring(rig, held_from, moved_at);
  if (psm.invalid > 0) {
    EXPECT_GT(psm.feature_holds, 0u) << "features lost during the ECM's hold, yet the controller did not hold";
    EXPECT_GT(psm.task_holds, 0u) << "features lost during the ECM's hold, yet the task did not hold";
  } else {
    EXPECT_EQ(psm.feature_holds, 0u);
    EXPECT_GT(psm.max_speed, kStillSpeed) << "features kept, yet the arm did not move during the ECM's hold";
  }

  const std::string sim_log = hfv::testing::ReadFile(rig.dir() + "/sim.log");
  const long ecm_holds = hfv::testing::CountInLine(sim_log, "hfv-sim: ECM commands:", "holds");
  const long ecm_timeouts = hfv::testing::CountInLine(sim_log, "hfv-sim: ECM commands:", "lockstep timeouts");
  EXPECT_GE(ecm_holds, 1) << "the sim's exit line counts no ECM watchdog hold";
  EXPECT_LE(rig.PeakForce(), rig.system().task().f_max_n());
  ExpectCompletedOnce(name, rig);
  ExpectJudgedAtTheBar(name, rig);
  std::printf(
      "[%s] killed at tick %llu, restarted at tick %llu; last command of the first hfv-ecm: tick %llu; ECM still from "
      "tick %llu (watchdog %.3f s) to %llu (%.2f s sim, %zu ticks recorded); first command of the restarted one: "
      "tick %llu, %.2f s wall after the restart; yaw/pitch travel after the hold %.4f rad; PSM over the hold: %zu of "
      "%zu frames invalid, %zu controller feature holds, %zu task HOLD ticks, arm max joint speed %.2e (%s); sim: "
      "ECM lockstep timeouts %ld, ECM watchdog holds %ld; task DONE at %.3f s sim\n",
      name.c_str(), static_cast<unsigned long long>(kill_tick), static_cast<unsigned long long>(restart_tick),
      static_cast<unsigned long long>(last_before),
      static_cast<unsigned long long>(held_from), watchdog_s, static_cast<unsigned long long>(moved_at),
      (moved_at - held_from) * tick_s, held_ticks, static_cast<unsigned long long>(first_after),
      Seconds(first_after_wall - restart_wall), travel, psm.invalid, psm.frames, psm.feature_holds, psm.task_holds,
      psm.max_speed, psm.invalid > 0 ? "features lost: the task held" : "features kept: the task went on",
      ecm_timeouts, ecm_holds, rig.LatestTask()->header().stamp_ns() * 1e-9);
}

// SIGSTOP of hfv-ecm for 2 s of wall time during spot 0's SERVO, then SIGCONT. 2 s is shorter than the wall timeout
// (5 s) and the participant lease (3 s): the sim's ECM writer stays matched, so in lockstep the sim waits for the
// ECM command of the tick and the whole loop with it; no sim time passes, so neither the ECM's watchdog nor any
// PSM timeout acts: no lockstep timeout (PSM or ECM), no sim hold, no task hold, and after SIGCONT the loop goes on
// from the tick it was in. The task completes and every spot meets the bar.
TEST(Fault, StopEcmTwoSecondsDuringServoIsRiddenOut) {
  const std::string name = "stop_ecm";
  Rig rig(name, EcmOverlay(), "lockstep", true);
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 1.0));
  ASSERT_FALSE(rig.ecm_commands.empty()) << "no ECM/servo_jp recorded: is hfv-ecm running?";
  const uint64_t stop_tick = rig.last_tick;
  rig.Proc("ecm").Signal(SIGSTOP);
  const auto stopped = SteadyClock::now();
  rig.WaitUntil([&] { return SteadyClock::now() - stopped >= 2000ms; }, 10s, "the stop's duration");
  const uint64_t cont_tick = rig.last_tick;
  rig.Proc("ecm").Signal(SIGCONT);
  const auto continued = SteadyClock::now();
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.last_tick >= cont_tick + 30 || rig.TaskEnded(); }, 30s,
                            "the loop to go on after SIGCONT"));
  const double resume_wall_s = Seconds(SteadyClock::now() - continued);
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();

  // The sim waited: at most the tick in flight passed while hfv-ecm was stopped.
  EXPECT_LE(cont_tick, stop_tick + 2) << "ticks went on while hfv-ecm was stopped";
  uint64_t timeouts = 0, sim_holds = 0;
  for (const auto& [tick, st] : rig.sim_status) {
    timeouts = std::max(timeouts, st.lockstep_timeouts);
    sim_holds += st.holding ? 1 : 0;
  }
  EXPECT_EQ(timeouts, 0u) << "the PSM's lockstep wall timeout acted";
  EXPECT_EQ(sim_holds, 0u) << "the sim held the arm";
  for (const auto& [tick, t] : rig.task) EXPECT_NE(t.phase(), msg::PHASE_HOLD) << "task HOLD at tick " << tick;
  const std::string sim_log = hfv::testing::ReadFile(rig.dir() + "/sim.log");
  const long ecm_timeouts = hfv::testing::CountInLine(sim_log, "hfv-sim: ECM commands:", "lockstep timeouts");
  const long ecm_holds = hfv::testing::CountInLine(sim_log, "hfv-sim: ECM commands:", "holds");
  EXPECT_EQ(ecm_timeouts, 0) << "the sim's ECM wait timed out";
  // The ECM's commands of every tick from before the stop to well after it were applied: none missing.
  size_t missing = 0;
  for (uint64_t t = stop_tick; t <= cont_tick + 30; ++t) missing += rig.ecm_commands.count(t) ? 0 : 1;
  EXPECT_EQ(missing, 0u) << "ECM commands missing around the stop";
  EXPECT_LE(rig.PeakForce(), rig.system().task().f_max_n());
  ExpectCompletedOnce(name, rig);
  ExpectJudgedAtTheBar(name, rig);
  std::printf("[%s] stopped at tick %llu for 2 s wall, continued at tick %llu; the loop went on 30 ticks %.2f s wall "
              "after SIGCONT; PSM lockstep timeouts %llu, sim hold ticks %llu; sim's ECM line: lockstep timeouts %ld, "
              "watchdog holds %ld (over the whole run); task DONE at %.3f s sim\n",
              name.c_str(), static_cast<unsigned long long>(stop_tick), static_cast<unsigned long long>(cont_tick),
              resume_wall_s, static_cast<unsigned long long>(timeouts), static_cast<unsigned long long>(sim_holds),
              ecm_timeouts, ecm_holds, rig.LatestTask()->header().stamp_ns() * 1e-9);
}

// Message loss on the command path (docs/METHOD.md §Network, §Tests): hfv-controller (hfv/target_pose, hfv/control_status) and
// hfv-ik (PSM1/servo_jp, PSM1/ik_status) drop 20 % and then 50 % of their outgoing user DATA datagrams
// (--inject-loss: Fast DDS's test_UDPv4TransportDescriptor, UDP only, evenly spread). The path's QoS in lockstep
// is RELIABLE, VOLATILE, KEEP_LAST 64 (command and status classes, heartbeat period 50 ms): every lost sample is
// repaired by retransmission, so the run must be the same, tick for tick and bit for bit, as the one without
// loss, only slower in wall time. The drop counts each process prints at exit must show the loss took place.
TEST(Fault, CommandPathLoss20And50PercentIsRepairedAndChangesNothing) {
  auto run = [](const std::string& name, double percent, double* wall_s) {
    auto rig = std::make_unique<Rig>(name, kOneSpot);
    if (percent > 0.0) {
      for (const char* s : {"controller", "ik"}) rig->extra_args[s] = {"--inject-loss", std::to_string(percent)};
    }
    const auto start = SteadyClock::now();
    rig->StartAll();
    EXPECT_TRUE(rig->WaitUntil([&] { return rig->TaskEnded(); }, 240s, "the task to end")) << name;
    *wall_s = Seconds(SteadyClock::now() - start);
    rig->StopAll();
    return rig;
  };
  double base_wall = 0.0;
  const auto base = run("loss_0", 0.0, &base_wall);
  ASSERT_TRUE(base->TaskEnded());
  ExpectCompletedOnce("loss_0", *base);
  // A normal run: the sim's force guard never acts.
  EXPECT_EQ(base->ForceLimited(), 0u) << "the force guard cut back commands in a normal run";
  const uint64_t done_tick = base->LatestTask()->header().tick();
  for (const double percent : {20.0, 50.0}) {
    const std::string name = "loss_" + std::to_string(static_cast<int>(percent));
    double wall = 0.0;
    const auto lossy = run(name, percent, &wall);
    ASSERT_TRUE(lossy->TaskEnded()) << name;
    ExpectCompletedOnce(name, *lossy);
    EXPECT_EQ(lossy->LatestTask()->header().tick(), done_tick) << name;
    // Ticks the test's own reader missed in either run (its writer-side match can complete after tick 0) are
    // not compared; every tick both recorded must be the same.
    size_t compared = 0, differing = 0;
    for (const auto& [tick, a] : base->truth) {
      if (tick > done_tick) break;
      auto b = lossy->truth.find(tick);
      if (b == lossy->truth.end()) continue;
      compared++;
      if (std::memcmp(a.tip, b->second.tip, sizeof(a.tip)) != 0) differing++;
    }
    EXPECT_GT(compared, done_tick * 9 / 10) << name;
    EXPECT_EQ(differing, 0u) << name << ": the lossy run differs from the lossless one at " << differing << " ticks";
    std::string counts;
    for (const char* s : {"controller", "ik"}) {
      const std::string log = hfv::testing::ReadFile(lossy->dir() + "/" + s + ".log");
      const size_t at = log.find("loss injection: dropped ");
      ASSERT_NE(at, std::string::npos) << name << ": hfv-" << s << " printed no drop count";
      unsigned long long dropped = 0, total = 0;
      ASSERT_EQ(std::sscanf(log.c_str() + at, "loss injection: dropped %llu of %llu", &dropped, &total), 2) << name;
      EXPECT_GT(dropped, 100u) << name << " " << s;
      // Independent draws: the share dropped is binomial; allow 4 standard deviations.
      const double p = percent / 100.0, n = static_cast<double>(total);
      EXPECT_NEAR(100.0 * static_cast<double>(dropped) / n, percent, 400.0 * std::sqrt(p * (1.0 - p) / n))
          << name << " " << s;
      counts += std::string(" ") + s + " dropped " + std::to_string(dropped) + " of " + std::to_string(total) + ";";
    }
    std::printf("[%s] RELIABLE KEEP_LAST 64 command path:%s %zu ticks compared with the lossless run, %zu differ; "
                "wall %.1f s (lossless %.1f s)\n",
                name.c_str(), counts.c_str(), compared, differing, wall, base_wall);
  }
}

/// A writer of truncated (undecodable) samples on `topic`, with the real readers' QoS.
struct GarbageWriter {
  std::string topic;
  eprosima::fastdds::dds::DataWriter* writer = nullptr;
};
template <class PST>
GarbageWriter MakeGarbageWriter(hfv::dds::Participant& p, const hfv::dds::Topic<PST>& topic) {
  auto* t = p.GetTopic(topic.name, eprosima::fastdds::dds::TypeSupport(new hfv::testing::TruncatedSampleType<PST>()));
  return {topic.name, p.publisher()->create_datawriter_with_profile(t, p.Profile(topic.qos))};
}

// Malformed samples on every topic the services subscribe to, during spot 0's SERVO: a second participant of the
// test sends truncated CDR (undecodable) on each. Every service must count them (its heartbeat's bad_samples),
// drop them and go on: nothing crashes, holds or times out, and the spot completes once.
TEST(Fault, MalformedSamplesOnEverySubscribedTopicAreCountedAndDropped) {
  Rig rig("malformed", kOneSpot);
  rig.StartAll();
  ASSERT_TRUE(WaitIntoServo(rig, 0.5));
  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.clock_mode = "lockstep";
  o.name = "fault_test_garbage";
  hfv::dds::Participant p(o);
  std::vector<GarbageWriter> writers = {
      MakeGarbageWriter(p, topics::kClock),
      MakeGarbageWriter(p, topics::kMeasuredJs),
      MakeGarbageWriter(p, topics::kRawWrench),
      MakeGarbageWriter(p, topics::kImage),
      MakeGarbageWriter(p, topics::kFeatures),
      MakeGarbageWriter(p, topics::kSpotTargets),
      MakeGarbageWriter(p, topics::kMeasuredCf),
      MakeGarbageWriter(p, topics::kForceTare),
      MakeGarbageWriter(p, topics::kServoCp),
      MakeGarbageWriter(p, topics::kServoJp),
      MakeGarbageWriter(p, topics::kDirective),
      MakeGarbageWriter(p, topics::kLandmarkColours),
      MakeGarbageWriter(p, topics::kControlStatus),
      MakeGarbageWriter(p, topics::kHeartbeat),
  };
  for (auto& w : writers) ASSERT_NE(w.writer, nullptr) << w.topic;
  // Each topic has at least one reader among the services.
  const auto match_until = SteadyClock::now() + 20s;
  for (auto& w : writers) {
    eprosima::fastdds::dds::PublicationMatchedStatus st;
    while (SteadyClock::now() < match_until) {
      w.writer->get_publication_matched_status(st);
      if (st.current_count >= 1) break;
      rig.Poll();
      std::this_thread::sleep_for(20ms);
    }
    EXPECT_GE(st.current_count, 1) << w.topic << ": no reader matched the garbage writer";
  }
  char dummy[8] = {};
  // The image is BEST_EFFORT: a sample sent before hfv-camera's reader has matched the garbage writer (the
  // writer's side of the match, checked above, can come first) is lost for good, and CI once counted 4 of 5.
  // Truncated images one at a time until the camera has counted one: from then on its reader knows the writer.
  GarbageWriter& image = *std::find_if(writers.begin(), writers.end(),
                                       [](const GarbageWriter& w) { return w.topic == topics::kImage; });
  for (int i = 0; i < 40 && rig.bad_samples["camera"] == 0; ++i) {
    EXPECT_TRUE(image.writer->write(dummy));
    for (int k = 0; k < 25 && rig.bad_samples["camera"] == 0; ++k) {  // 0.5 s: the count comes in a heartbeat
      rig.Poll();
      std::this_thread::sleep_for(20ms);
    }
  }
  const uint64_t camera_before = rig.bad_samples["camera"];
  ASSERT_GT(camera_before, 0u) << "hfv-camera counted none of 40 truncated images";
  const uint64_t from_tick = rig.last_tick;
  for (int round = 0; round < 5; ++round) {
    for (auto& w : writers) EXPECT_TRUE(w.writer->write(dummy)) << w.topic;
    rig.Poll();
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(rig.WaitUntil([&] { return rig.TaskEnded(); }, 240s, "the task to end"));
  rig.StopAll();
  for (auto& w : writers) p.publisher()->delete_datawriter(w.writer);

  std::string counts;
  for (const char* s : kServices) {
    EXPECT_GT(rig.bad_samples[s], 0u) << "hfv-" << s << " counted no malformed sample";
    counts += std::string(" ") + s + " " + std::to_string(rig.bad_samples[s]) + ";";
  }
  // hfv-camera reads one topic from the services' side (the image; ground truth only for truth depth or the
  // oracle): every one of the 5 truncated images after the handshake is counted (its image reader deserialises
  // each sample).
  EXPECT_EQ(rig.bad_samples["camera"], camera_before + 5) << "hfv-camera did not count every truncated image";
  uint64_t timeouts = 0;
  for (const auto& [tick, s] : rig.sim_status) {
    if (tick >= from_tick) timeouts = std::max(timeouts, s.lockstep_timeouts);
  }
  EXPECT_EQ(timeouts, 0u) << "a malformed sample stalled the loop";
  const double peak = rig.PeakForce();
  EXPECT_LE(peak, rig.system().task().f_max_n());
  ExpectCompletedOnce("malformed", rig);
  std::printf("[malformed] 5 truncated samples on each of %zu topics from tick %llu (hfv-camera had counted %llu "
              "before: the handshake); bad samples counted per service:%s lockstep timeouts %llu; task DONE at %.3f "
              "s sim, peak true force %.3f N\n",
              writers.size(), static_cast<unsigned long long>(from_tick),
              static_cast<unsigned long long>(camera_before), counts.c_str(),
              static_cast<unsigned long long>(timeouts), rig.LatestTask()->header().stamp_ns() * 1e-9, peak);
}

// Bad and missing config files: every service exits 1 at start and names the file and the bad field.
TEST(Fault, BadAndMissingConfigsExit1NamingTheField) {
  const std::string dir = hfv::testing::FreshDir("/tmp/hfv_fault_" + std::to_string(getpid()) + "_configs");
  std::string base = hfv::testing::ReadFile("configs/default.pbtxt");
  const std::string bad = dir + "/bad.pbtxt";
  const std::string from = "stiffness_n_per_m: 500";
  const size_t at = base.find(from);
  ASSERT_NE(at, std::string::npos);
  std::ofstream(bad) << base.replace(at, from.size(), "stiffness_n_per_m: -5");
  // A sensor range below f_max: the one config route to a force sensor that saturates in contact, refused.
  const std::string narrow = dir + "/narrow_sensor.pbtxt";
  {
    std::string c = hfv::testing::ReadFile("configs/default.pbtxt");
    const std::string sat = "saturation_force_n: 12";
    const size_t k = c.find(sat);
    ASSERT_NE(k, std::string::npos);
    std::ofstream(narrow) << c.replace(k, sat.size(), "saturation_force_n: 0.3");
  }
  // A gain out of its range (H above 1 per tick would overshoot the home pose every tick).
  const std::string gain = dir + "/gain_out_of_range.pbtxt";
  {
    std::string c = hfv::testing::ReadFile("configs/default.pbtxt");
    const std::string h = "home_gain_h: [0.1, 0.1, 0.1,";
    const size_t k = c.find(h);
    ASSERT_NE(k, std::string::npos);
    std::ofstream(gain) << c.replace(k, h.size(), "home_gain_h: [1.5, 0.1, 0.1,");
  }
  const std::string missing = dir + "/no_such_config.pbtxt";
  for (const char* s : kServices) {
    for (const auto& [path, expect] : {std::pair<std::string, std::string>{bad, "skin.stiffness_n_per_m"},
                                       {narrow, "force_sensor.saturation_force_n"},
                                       {gain, "controller.home_gain_h[0]"},
                                       {missing, "no_such_config.pbtxt"}}) {
      const std::string log = dir + "/" + s + "_" + path.substr(dir.size() + 1) + ".log";
      ChildProcess p({g_bin + "/" + s + "/hfv-" + s, "--config", path, "--domain", std::to_string(g_domain + 1)}, log);
      EXPECT_EQ(p.Wait(20000ms), 1) << s << " " << path << ": " << hfv::testing::ReadFile(log);
      const std::string out = hfv::testing::ReadFile(log);
      EXPECT_NE(out.find(expect), std::string::npos) << s << ": " << out;
      if (path == bad) {
        EXPECT_NE(out.find("bad.pbtxt"), std::string::npos) << s << ": the file is not named: " << out;
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}},
                                   "fault_test --domain N --bin BUILD/services")) {
    return 2;
  }
  const auto started = std::filesystem::file_time_type::clock::now();
  const int rc = RUN_ALL_TESTS();
  // The kill -9 cases leave the killed processes' data-sharing segments in /dev/shm.
  std::printf("fault_test: removed %d orphaned data-sharing segments\n",
              hfv::testing::RemoveOrphanDataSharingSegments(started));
  return rc;
}
