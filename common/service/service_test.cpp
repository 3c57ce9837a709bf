#include "service/service.hpp"

#include <gtest/gtest.h>

#include <sched.h>
#include <signal.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "config/config.hpp"

namespace hfv::service {
namespace {

const ServiceInfo kInfo{"hfv-test", "a test service", "reads nothing, writes nothing"};

ParseResult Parse(std::vector<const char*> args, const std::vector<std::string>& extra = {}) {
  args.insert(args.begin(), "hfv-test");
  return ParseCommandLine(static_cast<int>(args.size()), args.data(), kInfo, extra);
}

TEST(ServiceCommandLine, ParsesCommonFlags) {
  const auto r = Parse({"--config", "configs/default.pbtxt", "--domain", "7", "--clock", "realtime", "--seed", "3"},
                       {"--seed"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.config_path, "configs/default.pbtxt");
  EXPECT_EQ(r.options.domain_id, 7);
  EXPECT_EQ(r.options.clock_mode, "realtime");
  EXPECT_EQ(r.options.instance_name, "hfv-test");
  ASSERT_EQ(r.options.extra.size(), 2u);
  EXPECT_EQ(r.options.extra[1], "3");
}

TEST(ServiceCommandLine, HelpExplainsTheService) {
  const auto r = Parse({"--help"});
  ASSERT_EQ(r.outcome, ParseOutcome::kHelp);
  EXPECT_NE(r.message.find("--config FILE"), std::string::npos);
  EXPECT_NE(r.message.find("a test service"), std::string::npos);
  EXPECT_NE(r.message.find("reads nothing"), std::string::npos);
}

TEST(ServiceCommandLine, ErrorsNameTheProblem) {
  EXPECT_NE(Parse({}).message.find("--config FILE is required"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--bogus", "1"}).message.find("unknown argument '--bogus'"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--domain", "999"}).message.find("expected 0..232"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--clock", "fast"}).message.find("lockstep or realtime"), std::string::npos);
  EXPECT_NE(Parse({"--config"}).message.find("missing value"), std::string::npos);
  EXPECT_EQ(Parse({"--config", "x", "--domain", "12abc"}).outcome, ParseOutcome::kError);
}

TEST(ServiceCommandLine, RigAndHostFlags) {
  auto r = Parse({"--config", "x", "--rig", "bench_2", "--host-address", "10.203.0.2", "--discovery-server",
                  "10.203.0.3:11811"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.rig_id, "bench_2");
  EXPECT_EQ(r.options.host_address, "10.203.0.2");
  EXPECT_EQ(r.options.discovery_server, "10.203.0.3:11811");
  r = Parse({"--config", "x", "--host-address", "10.0.0.1", "--peers", "10.0.0.1,10.0.0.2"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.peers, (std::vector<std::string>{"10.0.0.1", "10.0.0.2"}));
  // A rig id is a partition name part: no separators, no wildcards.
  EXPECT_NE(Parse({"--config", "x", "--rig", "a*"}).message.find("letters, digits"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--rig", "a.b"}).message.find("letters, digits"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--host-address", "10.0.0.256", "--peers", "10.0.0.1"}).message.find("IPv4"),
            std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--host-address", "10.0.0.1"}).message.find("needs --peers"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--peers", "10.0.0.1"}).message.find("need --host-address"), std::string::npos);
  EXPECT_NE(Parse({"--config", "x", "--host-address", "10.0.0.1", "--discovery-server", "10.0.0.3"})
                .message.find("IP:PORT"),
            std::string::npos);
}

TEST(ServiceCommandLine, Ipv4AddressesAreCheckedStrictly) {
  EXPECT_TRUE(dds::IsIpv4Address("127.0.0.1"));
  EXPECT_TRUE(dds::IsIpv4Address("10.203.0.255"));
  for (const char* bad : {"", "1.2.3", "1.2.3.4.5", "1.2.3.256", "1..2.3", "a.b.c.d", "1.2.3.4 ", "1234.1.1.1"}) {
    EXPECT_FALSE(dds::IsIpv4Address(bad)) << bad;
  }
  std::string ip;
  uint32_t port = 0;
  EXPECT_TRUE(dds::ParseIpv4Endpoint("10.203.0.3:11811", &ip, &port));
  EXPECT_EQ(ip, "10.203.0.3");
  EXPECT_EQ(port, 11811u);
  for (const char* bad : {"10.0.0.1", "10.0.0.1:", "10.0.0.1:0", "10.0.0.1:65536", "10.0.0.1:80x", "10.0.0.1:-5",
                          "10.0.0:80", ":80", "10.0.0.1:123456"}) {
    EXPECT_FALSE(dds::ParseIpv4Endpoint(bad, &ip, &port)) << bad;
  }
}

TEST(ServiceCommandLine, RtPriorityFlag) {
  auto r = Parse({"--config", "x"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.rt_priority, kDefaultRtPriority);
  r = Parse({"--config", "x", "--rt-priority", "0"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.rt_priority, 0);
  EXPECT_NE(Parse({"--config", "x", "--rt-priority", "100"}).message.find("expected 0..99"), std::string::npos);
  EXPECT_EQ(Parse({"--config", "x", "--rt-priority", "5x"}).outcome, ParseOutcome::kError);
}

// The realtime priority is asked for only in realtime mode, by a loop service, with a priority; when asked, the
// thread is in SCHED_FIFO afterwards or the message says it was not permitted. Run on a thread of its own, so
// that the test's own threads keep their policy.
TEST(ServiceStartup, RealtimePriorityOnlyForTheRealtimeLoop) {
  CommonOptions o;
  o.config_path = "configs/default.pbtxt";
  Startup s = Resolve(o);
  ServiceInfo loop = kInfo;
  loop.realtime_loop = true;
  EXPECT_EQ(EnterRealtimePriority(s, loop), "");  // lockstep
  s.clock_mode = "realtime";
  EXPECT_EQ(EnterRealtimePriority(s, kInfo), "");  // not on the loop
  s.options.rt_priority = 0;
  EXPECT_EQ(EnterRealtimePriority(s, loop), "");  // turned off
  s.options.rt_priority = 1;
  std::string said;
  int policy = -1;
  std::thread t([&] {
    said = EnterRealtimePriority(s, loop);
    policy = sched_getscheduler(0);
  });
  t.join();
  if (said.rfind("running at realtime priority SCHED_FIFO 1", 0) == 0) {
    EXPECT_EQ(policy, SCHED_FIFO);
  } else {
    EXPECT_NE(said.find("not permitted"), std::string::npos) << said;
    EXPECT_EQ(policy, SCHED_OTHER);
  }
}

// A stage of the image's path runs rt_priority_raise above --rt-priority, and RaiseFifoPriority raises a
// SCHED_FIFO thread (hfv-sim's render threads) and leaves a normal one alone.
TEST(ServiceStartup, TheImagePathRunsAboveTheRestOfTheLoop) {
  CommonOptions o;
  o.config_path = "configs/default.pbtxt";
  Startup s = Resolve(o);
  s.clock_mode = "realtime";
  s.options.rt_priority = 3;
  ServiceInfo stage = kInfo;
  stage.realtime_loop = true;
  stage.rt_priority_raise = kImagePathRaise;
  std::string said;
  int entered = -1, raised = -1;
  bool raised_ok = false, normal_raised = true;
  std::thread normal([&] { normal_raised = RaiseFifoPriority(pthread_self(), 1); });
  normal.join();
  EXPECT_FALSE(normal_raised) << "a thread at normal priority was put in SCHED_FIFO";
  std::thread t([&] {
    said = EnterRealtimePriority(s, stage);
    sched_param p{};
    int policy = -1;
    if (pthread_getschedparam(pthread_self(), &policy, &p) == 0 && policy == SCHED_FIFO) entered = p.sched_priority;
    std::thread child([&] {  // inherits the stage's priority; then raised once more
      raised_ok = RaiseFifoPriority(pthread_self(), 1);
      sched_param q{};
      int child_policy = -1;
      if (pthread_getschedparam(pthread_self(), &child_policy, &q) == 0 && child_policy == SCHED_FIFO) {
        raised = q.sched_priority;
      }
    });
    child.join();
  });
  t.join();
  if (said.find("not permitted") != std::string::npos) {
    GTEST_SKIP() << "SCHED_FIFO not permitted here: " << said;
  }
  EXPECT_EQ(said, "running at realtime priority SCHED_FIFO " + std::to_string(3 + kImagePathRaise));
  EXPECT_EQ(entered, 3 + kImagePathRaise);
  EXPECT_TRUE(raised_ok);
  EXPECT_EQ(raised, 4 + kImagePathRaise);
}

TEST(ServiceStartup, AStageLeavesThePathBelowTheLoopAndComesBack) {
  // A thread at normal priority: nothing to leave, nothing changed.
  int normal_left = -1, normal_policy = -1;
  std::thread normal([&] {
    normal_left = LeaveThePath(10);
    sched_param p{};
    pthread_getschedparam(pthread_self(), &normal_policy, &p);
  });
  normal.join();
  EXPECT_EQ(normal_left, 0);
  EXPECT_NE(normal_policy, SCHED_FIFO);

  int left = -1, below = -1, back = -1, again = -1, low_left = -1;
  bool permitted = true;
  std::thread t([&] {
    sched_param p{};
    p.sched_priority = 10 + kImagePathRaise;  // a stage of the path at --rt-priority 10
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &p) != 0) {
      permitted = false;
      return;
    }
    int policy = -1;
    left = LeaveThePath(10);
    if (pthread_getschedparam(pthread_self(), &policy, &p) == 0 && policy == SCHED_FIFO) below = p.sched_priority;
    low_left = LeaveThePath(10);  // already below: nothing to do
    BackOnThePath(left);
    if (pthread_getschedparam(pthread_self(), &policy, &p) == 0 && policy == SCHED_FIFO) back = p.sched_priority;
    BackOnThePath(0);  // a no-op
    if (pthread_getschedparam(pthread_self(), &policy, &p) == 0 && policy == SCHED_FIFO) again = p.sched_priority;
  });
  t.join();
  if (!permitted) GTEST_SKIP() << "SCHED_FIFO not permitted here";
  EXPECT_EQ(left, 10 + kImagePathRaise);
  EXPECT_EQ(below, 9) << "the rest of the step runs below the loop (hfv-sim's physics at 10)";
  EXPECT_EQ(low_left, 0);
  EXPECT_EQ(back, 10 + kImagePathRaise);
  EXPECT_EQ(again, 10 + kImagePathRaise);
}

TEST(ServiceStartup, ResolvesTheShippedConfigAndFlagsOverride) {
  CommonOptions o;
  o.config_path = "configs/default.pbtxt";
  Startup s = Resolve(o);
  EXPECT_EQ(s.clock_mode, "lockstep");
  // The shipped config names its rig (dds.rig_id "rig0") but is in no partition unless --rig says so.
  EXPECT_FALSE(s.config.dds().rig_id().empty());
  EXPECT_EQ(ParticipantOptionsFor(s, "hfv-test").rig, "");
  EXPECT_EQ(s.domain_id, static_cast<int>(s.config.dds().domain_id()));
  EXPECT_NE(s.profiles_file.find("configs/dds/hfv_profiles.xml"), std::string::npos);
  o.domain_id = 42;
  o.clock_mode = "realtime";
  o.rig_id = "r2";
  s = Resolve(o);
  EXPECT_EQ(s.rig_id, "r2");
  EXPECT_EQ(ParticipantOptionsFor(s, "hfv-test").rig, "r2");
  EXPECT_EQ(s.domain_id, 42);
  EXPECT_EQ(s.clock_mode, "realtime");
}

TEST(ServiceStartup, SecurityIsOnUnlessTurnedOff) {
  unsetenv("HFV_SECURITY");
  CommonOptions o;
  o.config_path = "configs/default.pbtxt";
  // No flag, no environment: the PKI of deploy/up's default run folder, under the service's own identity.
  dds::ParticipantOptions p = ParticipantOptionsFor(Resolve(o), "hfv-sim");
  EXPECT_EQ(p.security_dir, dds::DefaultSecurityDir());
  EXPECT_EQ(p.identity, "hfv-sim");
  setenv("HFV_SECURITY", "/srv/pki", 1);
  EXPECT_EQ(ParticipantOptionsFor(Resolve(o), "hfv-sim").security_dir, "/srv/pki");
  setenv("HFV_SECURITY", "off", 1);
  EXPECT_EQ(ParticipantOptionsFor(Resolve(o), "hfv-sim").security_dir, "");
  // The flag wins over the environment.
  o.security = "/run/pki";
  o.identity = "hfv-ik";
  p = ParticipantOptionsFor(Resolve(o), "hfv-sim");
  EXPECT_EQ(p.security_dir, "/run/pki");
  EXPECT_EQ(p.identity, "hfv-ik");
  unsetenv("HFV_SECURITY");
  o.security = "off";
  EXPECT_EQ(ParticipantOptionsFor(Resolve(o), "hfv-sim").security_dir, "");
}

TEST(ServiceCommandLine, SecurityFlags) {
  auto r = Parse({"--config", "c.pbtxt", "--security", "off", "--identity", "hfv-operator"});
  ASSERT_EQ(r.outcome, ParseOutcome::kRun) << r.message;
  EXPECT_EQ(r.options.security, "off");
  EXPECT_EQ(r.options.identity, "hfv-operator");
  r = Parse({"--config", "c.pbtxt", "--identity", "a/b"});
  EXPECT_EQ(r.outcome, ParseOutcome::kError);
  EXPECT_NE(r.message.find("--identity 'a/b'"), std::string::npos) << r.message;
  r = Parse({"--config", "c.pbtxt", "--security", ""});
  EXPECT_EQ(r.outcome, ParseOutcome::kError);
}

TEST(ServiceMain, BadConfigExitsOneWithoutRunningTheBody) {
  const std::string path = ::testing::TempDir() + "/hfv_bad_service_config.pbtxt";
  std::ofstream(path) << "skin { stiffness_n_per_m: \"soft\" }\n";
  const char* argv[] = {"hfv-test", "--config", path.c_str()};
  bool ran = false;
  testing::internal::CaptureStderr();
  const int rc = Main(3, argv, kInfo, {}, [&](const Startup&) {
    ran = true;
    return 0;
  });
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(rc, 1);
  EXPECT_FALSE(ran);
  EXPECT_NE(err.find(path), std::string::npos) << err;
  EXPECT_NE(err.find("stiffness_n_per_m"), std::string::npos) << err;
  std::remove(path.c_str());
}

TEST(ServiceMain, BadCommandLineExitsTwo) {
  const char* argv[] = {"hfv-test", "--nope"};
  testing::internal::CaptureStderr();
  EXPECT_EQ(Main(2, argv, kInfo, {}, [](const Startup&) { return 0; }), 2);
  testing::internal::GetCapturedStderr();
}

TEST(ServiceSignals, SigtermSetsTheStopFlag) {
  InstallStopHandlers();
  EXPECT_FALSE(StopRequested());
  raise(SIGTERM);
  EXPECT_TRUE(StopRequested());
  EXPECT_TRUE(SleepUnlessStopped(std::chrono::milliseconds(1000)));
}

// A crash is reported on stderr (signal, then the backtrace's frames) and the process still dies of that signal.
TEST(ServiceSignals, AFatalSignalIsReportedWithABacktraceAndStillKills) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        InstallCrashReporter("hfv-crash-test");
        volatile int* null = nullptr;
        *null = 1;
      },
      testing::KilledBySignal(SIGSEGV), "hfv-crash-test: fatal signal 11 \\(SEGV\\); backtrace:\n.*\\[0x[0-9a-f]+\\]");
  EXPECT_EXIT(
      {
        InstallCrashReporter("hfv-crash-test");
        std::abort();
      },
      testing::KilledBySignal(SIGABRT), "hfv-crash-test: fatal signal 6 \\(ABRT\\); backtrace:");
}

}  // namespace
}  // namespace hfv::service
