// An operator pauses and resumes a running lockstep task from hfv-monitor (label integration, inside
// netns_run.sh): the six services of the closed loop as processes, hfv-monitor as a process, real DDS on the
// test's own domain. The monitor finds the domain in HFV_DOMAIN_ID and the clock mode from the running system
// (no --domain, no --clock). Checks, from the test's own recording and the supervisor's journal:
//   - `pub pause` without --yes and without a terminal is refused (exit 2) and journals nothing;
//   - `pub pause --yes` during SERVO: the supervisor's heartbeat says HOLD (reason operator), the task phase is
//     HOLD and stays HOLD while the sim clock runs on (longer than the hold rules' resume_hold_s);
//   - `pub resume --yes`: the task leaves HOLD; the interrupted approach ends as an OPERATOR_PAUSE abort, which
//     does not count against task.max_retries;
//   - the journal holds PAUSE then RESUME, both applied, with the monitor as origin, in that order.
//
// Usage: operator_test --domain N --bin BUILD/services [gtest flags]
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "loop_harness.hpp"
#include "supervisor/progress.hpp"

namespace {

using namespace std::chrono_literals;
using hfv::testing::ChildProcess;
using hfv::testing::Loop;
using hfv::testing::LoopOptions;
using hfv::testing::ReadFile;
namespace msg = hfv::msg;

int g_domain = 150;
std::string g_bin;

// Runs hfv-monitor with `args` (stdin from /dev/null: no terminal) and returns its exit code; output in `log`.
int Monitor(const std::string& args, const std::string& log) {
  ChildProcess p({"/bin/sh", "-c", "exec " + g_bin + "/monitor/hfv-monitor " + args + " < /dev/null"}, log);
  return p.Wait(std::chrono::seconds(30));
}

std::vector<hfv::journal::Record> OperatorRecords(const std::vector<hfv::journal::Record>& all) {
  std::vector<hfv::journal::Record> out;
  for (const auto& r : all) {
    if (r.has_operator_command()) out.push_back(r);
  }
  return out;
}

TEST(Operator, PauseAndResumeARunningLockstepTaskFromHfvMonitor) {
  ASSERT_FALSE(g_bin.empty()) << "pass --bin BUILD/services";
  LoopOptions o;
  o.test = "operator";
  o.name = "pause_resume";
  o.bin = g_bin;
  o.domain = g_domain;
  // One spot, and the slowest approach the config allows (0.1 mm/s over the last 3 mm: ~30 s of sim time in
  // SERVO), so that the pause lands in SERVO however fast the loop runs.
  o.overlay = "task { spots_to_visit: 1 }\ncontroller { approach_speed_m_per_s: 0.0001 }\n";
  Loop loop(o);
  const std::string journal = loop.dir() + "/journal";
  // The monitor's domain from the environment only (its children inherit it).
  ASSERT_EQ(setenv("HFV_DOMAIN_ID", std::to_string(g_domain).c_str(), 1), 0);
  loop.StartAll();
  auto phase = [&] {
    const msg::TaskState* t = loop.LatestTask();
    return t == nullptr ? 0xffffffffu : t->phase();
  };
  ASSERT_TRUE(loop.WaitUntil([&] { return phase() == msg::PHASE_SERVO; }, 120s, "the task in SERVO"));

  // Without --yes and without a terminal: refused before anything is sent.
  EXPECT_EQ(Monitor("pub pause", loop.dir() + "/monitor_refused.log"), 2) << ReadFile(loop.dir() + "/monitor_refused.log");
  EXPECT_NE(ReadFile(loop.dir() + "/monitor_refused.log").find("--yes"), std::string::npos);

  const size_t beats_before = loop.supervisor.size();
  const std::string pause_log = loop.dir() + "/monitor_pause.log";
  ASSERT_EQ(Monitor("pub pause --yes", pause_log), 0) << ReadFile(pause_log);
  const std::string pause_text = ReadFile(pause_log);
  EXPECT_NE(pause_text.find("clock mode lockstep (from hfv/clock)"), std::string::npos) << pause_text;
  EXPECT_NE(pause_text.find("acknowledged by"), std::string::npos) << pause_text;
  EXPECT_NE(pause_text.find("domain " + std::to_string(g_domain)), std::string::npos) << pause_text;

  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (size_t i = beats_before; i < loop.supervisor.size(); ++i) {
          if (loop.supervisor[i].state == msg::SERVICE_HOLD && loop.supervisor[i].hold_reason == msg::HOLD_OPERATOR) {
            return phase() == msg::PHASE_HOLD;
          }
        }
        return false;
      },
      30s, "the supervisor holding for the operator"));
  const uint64_t paused_at = loop.last_tick;
  // Paused: the clock runs on (3 s of sim time, beyond resume_hold_s), the task stays in HOLD.
  const uint64_t hold_ticks = static_cast<uint64_t>(std::ceil(3.0 / loop.tick_s()));
  ASSERT_TRUE(loop.WaitUntil([&] { return loop.last_tick >= paused_at + hold_ticks; }, 60s, "3 s of paused sim time"));
  for (auto it = loop.task.upper_bound(paused_at); it != loop.task.end(); ++it) {
    EXPECT_EQ(it->second.phase(), msg::PHASE_HOLD) << "tick " << it->first << ": the task left HOLD while paused";
  }
  EXPECT_EQ(phase(), msg::PHASE_HOLD);

  const std::string resume_log = loop.dir() + "/monitor_resume.log";
  ASSERT_EQ(Monitor("pub resume --yes", resume_log), 0) << ReadFile(resume_log);
  const uint64_t resumed_at = loop.last_tick;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        auto it = loop.task.upper_bound(resumed_at);
        for (; it != loop.task.end(); ++it) {
          if (it->second.phase() != msg::PHASE_HOLD) return true;
        }
        return false;
      },
      30s, "the task leaving HOLD after the resume"));
  loop.StopAll();

  const auto read = hfv::journal::ReadJournal(journal + "/journal.hfvj");
  ASSERT_FALSE(read.torn_tail);
  const auto ops = OperatorRecords(read.records);
  ASSERT_EQ(ops.size(), 2u) << "expected exactly PAUSE and RESUME (the refused request sent nothing)";
  EXPECT_EQ(ops[0].operator_command().action(), hfv::journal::PAUSE);
  EXPECT_EQ(ops[1].operator_command().action(), hfv::journal::RESUME);
  EXPECT_EQ(ops[0].operator_command().note(), "paused in SERVO at spot 0");
  for (const auto& r : ops) {
    EXPECT_TRUE(r.operator_command().applied()) << r.ShortDebugString();
    EXPECT_EQ(r.operator_command().origin().rfind("hfv-monitor@", 0), 0u) << r.ShortDebugString();
  }
  EXPECT_LT(ops[0].seq(), ops[1].seq());
  EXPECT_LT(ops[0].operator_command().request_id(), ops[1].operator_command().request_id());
  EXPECT_LT(ops[0].sim_time_ns(), ops[1].sim_time_ns());
  EXPECT_GE(ops[1].sim_time_ns() - ops[0].sim_time_ns(), static_cast<int64_t>(3.0e9) - 100'000'000);
  // The approach the pause interrupted is aborted as OPERATOR_PAUSE after the resume, and not counted.
  bool pause_abort = false;
  for (const auto& r : read.records) {
    if (r.has_spot_aborted() && r.seq() > ops[1].seq() &&
        r.spot_aborted().reason() == hfv::journal::OPERATOR_PAUSE) {
      pause_abort = true;
    }
  }
  EXPECT_TRUE(pause_abort) << "no OPERATOR_PAUSE abort after the resume";
  const auto progress = hfv::supervisor::Replay(read.records, 1);
  EXPECT_EQ(progress.spots[0].aborts, 0u);
  EXPECT_EQ(progress.last_operator_request, ops[1].operator_command().request_id());
  // The supervisor's log shows the journal records as they were written.
  const std::string sup_log = ReadFile(loop.dir() + "/supervisor.log");
  EXPECT_NE(sup_log.find("operator_command { action: PAUSE"), std::string::npos);
  EXPECT_NE(sup_log.find("operator_command { action: RESUME"), std::string::npos);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}},
                                   "operator_test --domain N --bin BUILD/services")) {
    return 2;
  }
  const auto started = std::filesystem::file_time_type::clock::now();
  const int rc = RUN_ALL_TESTS();
  std::printf("operator_test: removed %d orphaned data-sharing segments\n",
              hfv::testing::RemoveOrphanDataSharingSegments(started));
  return rc;
}
