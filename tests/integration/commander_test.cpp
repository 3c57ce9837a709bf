// Command integrity on the real closed loop (docs/FAULTS.md, label fault; domains 200..204): the six service binaries
// in the test's network namespace, a one-spot scene, the test's own recording (tests/integration/loop_harness.hpp).
//   - one commander: a second hfv-ik started during SERVO writes PSM1/servo_jp beside the first; hfv-sim refuses
//     its commands, holds the arm (SIM_HOLD_FOREIGN_COMMANDER) naming the refused writer's process, keeps the true
//     force at most task.f_max_n and the arm still, until the operator clears it (hfv-monitor pub clear-commander)
//     once the intruder is gone; the loop then resumes without a jump and the spot is stitched once;
//   - one config: hfv-force started with a config that differs in one field holds the task (HOLD_CONFIG_MISMATCH,
//     hfv-supervisor's log names hfv-force) with the arm still; restarted with the loop's config, the task goes on.
// Usage: commander_test --domain N --bin DIR (the build's services/ directory).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include <google/protobuf/text_format.h>

#include <fstream>

#include "child_process.hpp"
#include "config/system_config.hpp"
#include "loop_harness.hpp"

namespace {

namespace msg = hfv::msg;
using hfv::testing::ChildProcess;
using hfv::testing::Seconds;
using hfv::testing::SteadyClock;
using namespace std::chrono_literals;

int g_domain = 200;
std::string g_bin;

/// Joint speed below which the arm counts as still (rad/s, m/s).
constexpr double kStillSpeed = 1e-3;

const std::string kOneSpot = "task { spots_to_visit: 1 }\nsim { lockstep_wall_timeout_s: 5 }\n";

hfv::testing::LoopOptions Options(const std::string& name, const std::string& overlay, int domain_offset = 0) {
  hfv::testing::LoopOptions o;
  o.test = "commander";
  o.name = name;
  o.overlay = overlay;
  o.bin = g_bin;
  o.domain = g_domain + domain_offset;
  return o;
}

/// Waits until spot 0 has been servoed for `into_servo_s` of sim time.
bool WaitIntoServo(hfv::testing::Loop& loop, double into_servo_s) {
  double servo_start_s = -1.0;
  return loop.WaitUntil(
      [&] {
        const msg::TaskState* t = loop.LatestTask();
        if (servo_start_s < 0.0 && t != nullptr && t->phase() == msg::PHASE_SERVO && t->current_spot() == 0) {
          servo_start_s = t->header().stamp_ns() * 1e-9;
        }
        return servo_start_s >= 0.0 && !loop.truth.empty() &&
               loop.truth.rbegin()->second.sim_s >= servo_start_s + into_servo_s;
      },
      180s, "spot 0 in SERVO");
}

int Monitor(const std::string& args, const std::string& log) {
  ChildProcess p({"/bin/sh", "-c", "exec " + g_bin + "/monitor/hfv-monitor " + args + " < /dev/null"}, log);
  return p.Wait(std::chrono::seconds(30));
}

TEST(Commander, SecondIkDuringServoMakesTheSimHoldNamingItUntilCleared) {
  hfv::testing::Loop loop(Options("second_ik", kOneSpot));
  const double f_max = loop.system().task().f_max_n();
  loop.StartAll();
  ASSERT_TRUE(WaitIntoServo(loop, 1.0));
  const uint64_t intrude_tick = loop.last_tick;
  // The intruder: the same binary and config, a process of its own (its own participant and writer GUID).
  auto intruder = std::make_unique<ChildProcess>(loop.Args("ik"), loop.dir() + "/ik_second.log");
  const pid_t intruder_pid = intruder->pid();

  uint64_t hold_tick = 0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (auto it = loop.sim_status.lower_bound(intrude_tick); it != loop.sim_status.end(); ++it) {
          if (it->second.holding && it->second.cause == msg::SIM_HOLD_FOREIGN_COMMANDER) {
            hold_tick = it->first;
            return true;
          }
        }
        return false;
      },
      60s, "the sim's hold for a foreign commander"));
  const hfv::testing::SimStatusRow hold = loop.sim_status.at(hold_tick);
  // Every hfv participant announces its process id with discovery, and the sim names a writer by it.
  const std::string pid = "pid " + std::to_string(intruder_pid) + ",";
  EXPECT_NE(hold.foreign_commander.find(pid), std::string::npos)
      << "the hold does not name the second hfv-ik (pid " << intruder_pid << "): '" << hold.foreign_commander << "'";
  EXPECT_GE(hold.rejected_foreign, 1u);
  EXPECT_NE(hfv::testing::ReadFile(loop.dir() + "/sim.log").find("refused PSM1/servo_jp from a second writer (" + pid),
            std::string::npos)
      << "the sim's log does not name the intruder";

  // Held while both run: 2 s of sim time; the arm still from 0.2 s after the hold began.
  const double hold_s = hold.hold_started_s;
  ASSERT_TRUE(loop.WaitUntil([&] { return loop.last_tick * loop.tick_s() >= hold_s + 2.0; }, 60s, "2 s of hold"));
  const uint64_t clear_tick = loop.last_tick;
  for (auto it = loop.sim_status.upper_bound(hold_tick); it != loop.sim_status.end(); ++it) {
    EXPECT_TRUE(it->second.holding && it->second.cause == msg::SIM_HOLD_FOREIGN_COMMANDER)
        << "the hold ended without the operator, at tick " << it->first;
    if (!it->second.holding) break;
  }
  double max_speed_held = 0.0;
  size_t held_ticks = 0;
  for (const auto& [tick, j] : loop.joints) {
    if (tick * loop.tick_s() < hold_s + 0.2 || tick > clear_tick) continue;
    max_speed_held = std::max(max_speed_held, j.max_speed);
    held_ticks++;
  }
  EXPECT_GT(held_ticks, 30u);
  EXPECT_LT(max_speed_held, kStillSpeed) << "the arm moved during the hold";

  // The operator removes the intruder and clears the hold.
  EXPECT_EQ(intruder->Kill(), 0) << hfv::testing::ReadFile(loop.dir() + "/ik_second.log");
  const std::string clear_log = loop.dir() + "/monitor_clear.log";
  ASSERT_EQ(Monitor("--domain " + std::to_string(loop.options().domain) + " --clock lockstep pub clear-commander --yes",
                    clear_log),
            0)
      << hfv::testing::ReadFile(clear_log);
  uint64_t resumed_tick = 0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (auto it = loop.sim_status.upper_bound(clear_tick); it != loop.sim_status.end(); ++it) {
          if (!it->second.holding) {
            resumed_tick = it->first;
            return true;
          }
        }
        return false;
      },
      60s, "the sim to leave the hold after clear-commander"));
  // No jump: the first command after the hold is within 0.05 (rad or m) of the measured joints.
  double jump = -1.0;
  for (const auto& [tick, c] : loop.commands) {
    if (tick < resumed_tick - 1 || !loop.joints.count(tick)) continue;
    jump = 0.0;
    for (int i = 0; i < 6; ++i) jump = std::max(jump, std::abs(c.q[i] - loop.joints.at(tick).q[i]));
    break;
  }
  EXPECT_GE(jump, 0.0) << "no command recorded after the hold";
  EXPECT_LT(jump, 0.05);

  ASSERT_TRUE(loop.WaitUntil([&] { return loop.TaskEnded(); }, 240s, "the task to end"));
  loop.StopAll();
  const double peak = loop.PeakForce();
  EXPECT_LE(peak, f_max);
  hfv::testing::ExpectCompletedOnce("second_ik", loop, loop.dir() + "/journal");
  std::printf("[second_ik] intruder pid %d started at tick %llu; sim held from tick %llu (%.3f s sim) naming '%s', "
              "%llu commands refused; arm still during the hold (max joint speed %.1e over %zu ticks); cleared at "
              "tick %llu, left the hold at tick %llu, first command %.2e from the measured joints; task DONE at "
              "%.3f s sim; peak true force %.3f N (f_max %.1f N)\n",
              static_cast<int>(intruder_pid), static_cast<unsigned long long>(intrude_tick),
              static_cast<unsigned long long>(hold_tick), hold_s, hold.foreign_commander.c_str(),
              static_cast<unsigned long long>(loop.sim_status.rbegin()->second.rejected_foreign), max_speed_held,
              held_ticks, static_cast<unsigned long long>(clear_tick), static_cast<unsigned long long>(resumed_tick),
              jump, loop.LatestTask()->header().stamp_ns() * 1e-9, peak, f_max);
}

TEST(Commander, AServiceRunningAnotherConfigHoldsTheTaskAndIsNamed) {
  // hold_fault_s long enough that the held task is not ended by it while the test looks.
  hfv::testing::Loop loop(Options("digest", "task { spots_to_visit: 1 hold_fault_s: 600 }\nsim { lockstep_wall_timeout_s: 5 }\n", 1));
  // hfv-force's config: the loop's, with one field changed (a task setting hfv-force does not even use).
  auto other = hfv::config::LoadSystemConfig(loop.config_path());
  other.mutable_task()->set_dwell_s(other.task().dwell_s() + 0.25);
  std::string text;
  ASSERT_TRUE(google::protobuf::TextFormat::PrintToString(other, &text));
  const std::string other_path = loop.dir() + "/config_other.pbtxt";
  std::ofstream(other_path) << text;
  std::vector<std::string> force_args = loop.Args("force");
  for (size_t i = 0; i + 1 < force_args.size(); ++i) {
    if (force_args[i] == "--config") force_args[i + 1] = other_path;
  }
  for (const char* s : {"sim", "camera", "controller", "ik", "supervisor"}) loop.Start(s);
  auto force = std::make_unique<ChildProcess>(force_args, loop.dir() + "/force.log");

  size_t held_from = 0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (size_t i = 0; i < loop.supervisor.size(); ++i) {
          if (loop.supervisor[i].hold_reason == msg::HOLD_CONFIG_MISMATCH) {
            held_from = i;
            return true;
          }
        }
        return false;
      },
      90s, "the supervisor's HOLD (config mismatch)"));
  const std::string log = hfv::testing::ReadFile(loop.dir() + "/supervisor.log");
  EXPECT_NE(log.find("hfv-force runs another config"), std::string::npos) << "the supervisor does not name hfv-force";
  // 2 s of sim time held: never into SERVO, the arm still.
  const uint64_t from_tick = loop.last_tick;
  ASSERT_TRUE(loop.WaitUntil([&] { return (loop.last_tick - from_tick) * loop.tick_s() >= 2.0; }, 60s, "2 s held"));
  for (const auto& [tick, t] : loop.task) EXPECT_NE(t.phase(), msg::PHASE_SERVO) << "SERVO at tick " << tick;
  double max_speed = 0.0;
  for (const auto& [tick, j] : loop.joints) {
    if (tick >= from_tick + 6) max_speed = std::max(max_speed, j.max_speed);
  }
  EXPECT_LT(max_speed, kStillSpeed) << "the arm moved while the task was held";

  // hfv-force restarted with the loop's config: the hold ends and the task goes on into SERVO.
  EXPECT_EQ(force->Kill(), 0);
  force = std::make_unique<ChildProcess>(loop.Args("force"), loop.dir() + "/force.log");
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        const msg::TaskState* t = loop.LatestTask();
        return t != nullptr && t->phase() == msg::PHASE_SERVO;
      },
      120s, "the task in SERVO after hfv-force runs the loop's config"));
  EXPECT_NE(hfv::testing::ReadFile(loop.dir() + "/supervisor.log").find("hfv-force runs this supervisor's config again"),
            std::string::npos);
  loop.StopAll();
  EXPECT_EQ(force->Kill(), 0);
  std::printf("[digest] hfv-force with task.dwell_s changed: supervisor HOLD (config mismatch) from heartbeat %zu, "
              "arm max joint speed %.1e while held; restarted with the loop's config: SERVO\n",
              held_from, max_speed);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}},
                                   "commander_test --domain N --bin BUILD/services")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
