// The default scenario over three hosts (docs/DEPLOYMENT.md), run by multihost_run.sh: each host of the manifest
// (configs/deploy/three_hosts.manifest) is a network namespace with one veth link to a bridge, and its services
// are started there the way a user starts them on a real host: `deploy/up --manifest M --host H` (supervisord,
// the host's address, the manifest's discovery: unicast initial peers, or a Fast DDS Discovery Server). This test
// is the observer on one host; it records the run over the same network and discovery.
//
// During spot 1's SERVO it cuts the controller host's link at the switch (`ip link set p-ctrl down`) for longer
// than the participant lease, then heals it. Checked from the recording:
//   - the arm holds: the sim's lockstep timeout, then its watchdog hold begins within sim.watchdog_s (+ one
//     tick) of sim time after the last command applied, and the arm is still during the cut;
//   - after the heal the loop resumes by itself (nothing restarted) and the task completes: every spot stitched
//     exactly once, none skipped or failed, the true force never above f_max + margin, and the recording holds
//     every tick from 0 to the end.
// Usage: multihost_run.sh multihost_test --domain N --bin DIR --manifest FILE --observer HOST --cut HOST
//        (the script adds --prefix, --hosts and the observer's --host-address and --peers or --discovery-server)
// HFV_DDS_LOG_INFO=1 turns on Fast DDS's log (e.g. "INCOMPATIBLE QOS ... Different Partitions") for the observer.
#include <fastdds/dds/log/Log.hpp>
#include <gtest/gtest.h>
#include <libgen.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "loop_harness.hpp"

namespace {

namespace msg = hfv::msg;
using hfv::testing::ChildProcess;
using hfv::testing::Loop;
using hfv::testing::LoopOptions;
using hfv::testing::Seconds;
using hfv::testing::SteadyClock;
using namespace std::chrono_literals;

int g_domain = 175;
std::string g_bin, g_manifest, g_prefix, g_hosts, g_cut, g_address, g_server, g_peers, g_observer;
/// DDS Security: the one PKI of every host and the observer ("", as ctest runs it: off; the shipped manifest has
/// a Discovery Server, which does not work under DDS Security yet: docs/DEPLOYMENT.md §Security).
std::string g_pki;

constexpr double kForceMarginN = 0.3;
constexpr double kStillSpeed = 1e-3;

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string x;
  while (std::getline(ss, x, ',')) out.push_back(x);
  return out;
}

std::string RepoRoot() {
  char* cwd = getcwd(nullptr, 0);
  std::string r(cwd);
  std::free(cwd);
  return r;
}

/// Runs `argv` to its end; its exit code (or -1 after `timeout`).
int Run(const std::vector<std::string>& argv, const std::string& log, std::chrono::seconds timeout = 60s) {
  ChildProcess p(argv, log);
  return p.Wait(timeout);
}

/// The switch port of `host` down or up (the other end of the host's only link).
void SetLink(const std::string& host, bool up, const std::string& log) {
  ASSERT_EQ(Run({"/usr/sbin/ip", "-n", g_prefix + "-sw", "link", "set", "p-" + host, up ? "up" : "down"}, log), 0)
      << hfv::testing::ReadFile(log);
}

/// The switch's UDP counters (multihost_run.sh's nftables table `bridge hfvc`): packets and bytes per rule
/// comment ("meta", "user", "udp"); empty when there is no such table (no nft).
struct Traffic {
  uint64_t packets = 0, bytes = 0;
};
std::map<std::string, Traffic> ReadCounters(const std::string& log) {
  std::map<std::string, Traffic> out;
  if (Run({"/usr/sbin/ip", "netns", "exec", g_prefix + "-sw", "nft", "list", "table", "bridge", "hfvc"}, log) != 0) return out;
  std::istringstream in(hfv::testing::ReadFile(log));
  std::string line;
  while (std::getline(in, line)) {
    unsigned long long p = 0, b = 0;
    char name[32] = {0};
    const size_t at = line.find("counter packets ");
    if (at == std::string::npos) continue;
    if (std::sscanf(line.c_str() + at, "counter packets %llu bytes %llu comment \"%31[a-z]\"", &p, &b, name) == 3) {
      out[name] = {p, b};
    }
  }
  return out;
}

/// Every host's services under its own supervisord, started inside the host's namespace (deploy/up).
class Hosts {
 public:
  explicit Hosts(const Loop& loop) : loop_(loop) {
    setenv("HFV_BUILD_DIR", BuildDir().c_str(), 1);
    // One PKI for every host (and the observer, identity hfv-test), as a deployment copies it to each.
    for (const auto& h : Split(g_hosts)) {
      const std::string run = loop.dir() + "/" + h;
      const std::string log = loop.dir() + "/up_" + h + ".log";
      const int rc = Run({"/usr/sbin/ip", "netns", "exec", g_prefix + "-" + h, RepoRoot() + "/deploy/up", "--manifest",
                          g_manifest, "--host", h, "--run", run, "--config", loop.config_path(), "--domain",
                          std::to_string(g_domain), "--clock", "lockstep", "--await-extra", "observer", "--journal",
                          loop.dir() + "/journal", "--security", g_pki.empty() ? "off" : g_pki},
                         log);
      EXPECT_EQ(rc, 0) << h << ": " << hfv::testing::ReadFile(log);
      if (rc == 0) runs_.push_back({h, run});
    }
  }
  ~Hosts() { Down(); }
  /// deploy/down on every host: each service gets SIGTERM (supervisord waits for it).
  void Down() {
    for (const auto& [h, run] : runs_) {
      Run({"/usr/sbin/ip", "netns", "exec", g_prefix + "-" + h, RepoRoot() + "/deploy/down", "--run", run},
          loop_.dir() + "/down_" + h + ".log");
    }
    runs_.clear();
  }
  static std::string BuildDir() {
    std::string b = g_bin;
    while (!b.empty() && b.back() == '/') b.pop_back();
    return b.substr(0, b.rfind('/'));  // .../build/services -> .../build
  }

 private:
  const Loop& loop_;
  std::vector<std::pair<std::string, std::string>> runs_;
};

TEST(MultiHost, DefaultScenarioOverThreeHostsHoldsWhenTheControllerHostIsCutAndCompletesAfterTheHeal) {
  LoopOptions o;
  o.test = "multihost";
  o.name = "three_hosts";
  o.overlay = "sim { lockstep_wall_timeout_s: 5 }\n";
  o.bin = g_bin;
  o.domain = g_domain;
  o.heartbeat_name = "observer";
  o.host_address = g_address;
  o.discovery_server = g_server;
  o.peers = Split(g_peers);
  o.connect_later = true;
  o.security_dir = g_pki;
  Loop loop(o);
  const double watchdog_s = loop.system().sim().watchdog_s();
  const double wall_timeout_s = loop.system().sim().lockstep_wall_timeout_s();
  const double f_max = loop.system().task().f_max_n();
  const auto start_wall = SteadyClock::now();
  Hosts hosts(loop);
  ASSERT_FALSE(HasFailure()) << "a host's deploy/up failed";
  const auto up_wall = SteadyClock::now();
  loop.Connect();
  // Discovery: the sim starts tick 0 once every service of every host and the observer have found it (and it
  // them); the observer sees tick 0 once it matched the sim's writers. The counters split metatraffic (discovery,
  // liveliness) from user data (the services' heartbeats before tick 0) by port.
  ASSERT_TRUE(loop.WaitUntil([&] { return !loop.truth.empty(); }, 120s, "tick 0 at the observer"));
  const double to_tick0_s = Seconds(SteadyClock::now() - start_wall);
  const double connect_to_tick0_s = Seconds(SteadyClock::now() - up_wall);
  const auto at_tick0 = ReadCounters(loop.dir() + "/counters_tick0.log");

  // Spot 0 done, spot 1 servoed for 1 s of sim time.
  double servo_start_s = -1.0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        const msg::TaskState* t = loop.LatestTask();
        if (servo_start_s < 0.0 && t != nullptr && t->phase() == msg::PHASE_SERVO && t->current_spot() == 1) {
          servo_start_s = t->header().stamp_ns() * 1e-9;
        }
        return servo_start_s >= 0.0 && !loop.truth.empty() && loop.truth.rbegin()->second.sim_s >= servo_start_s + 1.0;
      },
      300s, "spot 1 in SERVO"));
  const double to_cut_wall_s = Seconds(SteadyClock::now() - start_wall);

  // Cut the controller host's link for the wall timeout plus 4 s: longer than the participant lease (3 s).
  const uint64_t cut_tick = loop.last_tick;
  const auto cut_wall = SteadyClock::now();
  SetLink(g_cut, false, loop.dir() + "/link.log");
  uint64_t hold_tick = 0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (auto it = loop.sim_status.lower_bound(cut_tick); it != loop.sim_status.end(); ++it) {
          if (it->second.holding) {
            hold_tick = it->first;
            return true;
          }
        }
        return false;
      },
      30s, "the sim's hold"));
  const hfv::testing::SimStatusRow hold = loop.sim_status.at(hold_tick);
  EXPECT_EQ(hold.cause, msg::SIM_HOLD_LOCKSTEP_TIMEOUT);
  uint64_t last_cmd_tick = 0;
  for (const auto& [tick, c] : loop.commands) {
    if (tick < hold_tick) last_cmd_tick = tick;
  }
  const double hold_after_cmd_s = hold.hold_started_s - static_cast<double>(last_cmd_tick) * loop.tick_s();
  const double wall_to_hold_s = Seconds(hold.wall - cut_wall);
  EXPECT_GE(hold_after_cmd_s, watchdog_s - 1e-9);
  EXPECT_LE(hold_after_cmd_s, watchdog_s + loop.tick_s() + 1e-9);
  EXPECT_LE(wall_to_hold_s, wall_timeout_s + 3.0);

  loop.WaitUntil([&] { return SteadyClock::now() - cut_wall >= std::chrono::duration<double>(wall_timeout_s + 4.0); },
                 60s, "the cut's duration");
  const uint64_t heal_tick = loop.last_tick;
  const auto heal_wall = SteadyClock::now();
  SetLink(g_cut, true, loop.dir() + "/link.log");

  double max_speed_held = 0.0;
  size_t held_ticks = 0;
  for (const auto& [tick, js] : loop.joints) {
    const double t = static_cast<double>(tick) * loop.tick_s();
    if (t < hold.hold_started_s + 0.2 || tick > heal_tick) continue;
    max_speed_held = std::max(max_speed_held, js.max_speed);
    held_ticks++;
  }
  EXPECT_GT(held_ticks, 10u) << "too few ticks recorded during the cut";
  EXPECT_LT(max_speed_held, kStillSpeed) << "the arm moved while the controller host was cut off";

  uint64_t resumed_tick = 0;
  ASSERT_TRUE(loop.WaitUntil(
      [&] {
        for (auto it = loop.sim_status.upper_bound(heal_tick); it != loop.sim_status.end(); ++it) {
          if (!it->second.holding) {
            resumed_tick = it->first;
            return true;
          }
        }
        return false;
      },
      90s, "the sim to leave its hold after the heal"));
  const double resume_wall_s = Seconds(loop.sim_status.at(resumed_tick).wall - heal_wall);

  ASSERT_TRUE(loop.WaitUntil([&] { return loop.TaskEnded(); }, 600s, "the task to end"));
  const double total_wall_s = Seconds(SteadyClock::now() - start_wall);
  loop.Poll();
  // The run up to the task's end: the sim goes on ticking while the hosts are taken down, and the observer's
  // readers (64 samples deep) are not drained meanwhile.
  const uint64_t end_tick = loop.task.empty() ? 0 : loop.task.rbegin()->first;
  const auto at_end = ReadCounters(loop.dir() + "/counters_end.log");
  hosts.Down();
  loop.Poll();

  hfv::testing::ExpectCompletedOnce("three_hosts", loop, loop.dir() + "/journal");
  EXPECT_LE(loop.PeakForce(), f_max + kForceMarginN);
  ASSERT_FALSE(loop.truth.empty());
  EXPECT_EQ(loop.truth.begin()->first, 0u);
  size_t recorded = 0;
  for (const auto& [tick, row] : loop.truth) recorded += tick <= end_tick;
  EXPECT_EQ(recorded, end_tick + 1) << "ticks up to the task's end (tick " << end_tick
                                    << ") missing from the observer's recording";
  // The metatraffic across the switch: every UDP packet but those to a participant's user-data port.
  auto meta = [](const std::map<std::string, Traffic>& c) {
    Traffic m;
    if (c.count("udp") == 0) return m;
    m.packets = c.at("udp").packets - c.at("user").packets;
    m.bytes = c.at("udp").bytes - c.at("user").bytes;
    return m;
  };
  const Traffic meta0 = meta(at_tick0), meta1 = meta(at_end);
  const Traffic user1 = at_end.count("user") ? at_end.at("user") : Traffic{};
  if (!at_end.empty()) {
    EXPECT_GT(meta0.packets, 0u) << "no metatraffic counted across the switch before tick 0";
    EXPECT_GT(user1.packets, 0u) << "no user data counted across the switch";
  }
  std::printf(
      "[multihost] discovery (%s): tick 0 at the observer %.2f s wall after the first host's deploy/up, %.2f s after "
      "the observer joined; metatraffic across the switch until tick 0: %llu packets, %llu bytes; over the whole "
      "run (%.1f s wall): metatraffic %llu packets, %llu bytes, user data %llu packets, %llu bytes%s\n",
      g_server.empty() ? "initial peers" : "discovery server", to_tick0_s, connect_to_tick0_s,
      static_cast<unsigned long long>(meta0.packets), static_cast<unsigned long long>(meta0.bytes),
      Seconds(SteadyClock::now() - start_wall), static_cast<unsigned long long>(meta1.packets),
      static_cast<unsigned long long>(meta1.bytes), static_cast<unsigned long long>(user1.packets),
      static_cast<unsigned long long>(user1.bytes), at_end.empty() ? " (no counters: nft missing)" : "");
  const msg::TaskState* t = loop.LatestTask();
  std::printf(
      "[multihost] %s over hosts %s (prefix %s, discovery: %s): spot 1 in SERVO %.1f s wall after the "
      "start; link of host %s cut at tick %llu: sim hold began %.3f s sim after the last applied command (tick "
      "%llu; watchdog %.3f s), seen %.2f s wall after the cut (lockstep wall timeout %.1f s); arm still (max joint "
      "speed %.1e over %zu ticks); link healed after %.1f s: the sim left the hold %.2f s wall later (tick %llu); "
      "task %s at %.3f s sim: %u of %u spots done, %u failed; peak true force %.3f N (f_max %.1f N); %zu of "
      "the %llu ticks up to the task's end recorded; %.1f s wall in all\n",
      o.name.c_str(), g_hosts.c_str(), g_prefix.c_str(),
      g_server.empty() ? ("initial peers " + g_peers).c_str() : ("server " + g_server).c_str(), to_cut_wall_s, g_cut.c_str(),
      static_cast<unsigned long long>(cut_tick), hold_after_cmd_s, static_cast<unsigned long long>(last_cmd_tick),
      watchdog_s, wall_to_hold_s, wall_timeout_s, max_speed_held, held_ticks, Seconds(heal_wall - cut_wall),
      resume_wall_s, static_cast<unsigned long long>(resumed_tick),
      t->phase() == msg::PHASE_DONE ? "DONE" : "not done", t->header().stamp_ns() * 1e-9, t->done_count(),
      t->spot_count(), t->failed_count(), loop.PeakForce(), f_max, recorded,
      static_cast<unsigned long long>(end_tick + 1), total_wall_s);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain,
                                   {{"--bin", &g_bin},
                                    {"--manifest", &g_manifest},
                                    {"--prefix", &g_prefix},
                                    {"--hosts", &g_hosts},
                                    {"--cut", &g_cut},
                                    {"--host-address", &g_address},
                                    {"--discovery-server", &g_server, false},
                                    {"--peers", &g_peers, false},
                                    {"--observer", &g_observer},
                                    {"--pki", &g_pki, false}},
                                   "multihost_run.sh multihost_test --domain N --bin BUILD/services --manifest FILE "
                                   "--observer HOST --cut HOST")) {
    return 2;
  }
  if (std::getenv("HFV_DDS_LOG_INFO") != nullptr) {
    eprosima::fastdds::dds::Log::SetVerbosity(eprosima::fastdds::dds::Log::Kind::Info);
  }
  return RUN_ALL_TESTS();
}
