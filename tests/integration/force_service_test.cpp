// hfv-force as a process (label `integration`, run inside `unshare -n` by netns_run.sh, domains 40..44):
// 1. lockstep: raw wrench ticks of a known profile come back one FilteredWrench per tick, with the same tick,
//    frame S, tared, equal to what common/force predicts for the same config, NaN input flagged; a tare request
//    re-tares; SIGTERM then exits 0;
// 2. realtime: when the raw input stops, it keeps publishing, flagged stale and unhealthy; input resumes: fresh;
// 3. a bad config exits 1 naming the field; 4. SIGTERM during the lockstep start-up handshake exits 0, and the
//    heartbeat says STARTING meanwhile.
// The hfv-force binary is given on the command line (--force-bin, from CMake). Every process started here runs
// in its own process group, which is killed when the test ends, passed or not.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "config/system_config.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "force/force_chain.hpp"
#include "model/force_params.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::force::Wrench;

int g_domain = 40;
std::string g_force_bin;
std::string g_tmp;  // a directory of this run for logs and configs

constexpr const char* kConfig = "configs/default.pbtxt";
constexpr int64_t kMs = 1000000;

std::string ReadFile(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// A started hfv-force: own process group, stdout and stderr into a log file; killed (group) on destruction.
class Service {
 public:
  Service(const std::vector<std::string>& args, const std::string& log_name) : log_(g_tmp + "/" + log_name) {
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      const int fd = open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
      }
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(g_force_bin.c_str()));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(g_force_bin.c_str(), argv.data());
      _exit(127);
    }
    if (pid_ > 0) setpgid(pid_, pid_);
  }
  ~Service() {
    if (pid_ <= 0 || exited_) return;
    kill(-pid_, SIGTERM);
    int status = 0;
    if (WaitExit(5s, &status)) return;
    kill(-pid_, SIGKILL);
    waitpid(pid_, &status, 0);
  }
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  pid_t pid() const { return pid_; }
  void Signal(int sig) { kill(-pid_, sig); }
  /// Waits up to `timeout` for the process to exit; *status as from waitpid.
  bool WaitExit(std::chrono::milliseconds timeout, int* status) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      if (waitpid(pid_, status, WNOHANG) == pid_) {
        exited_ = true;
        return true;
      }
      std::this_thread::sleep_for(10ms);
    }
    return false;
  }
  /// Waits up to `timeout` until the log contains `text`.
  bool WaitLog(const std::string& text, std::chrono::milliseconds timeout) const {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      if (Log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  std::string Log() const { return ReadFile(log_); }

 private:
  std::string log_;
  pid_t pid_ = -1;
  bool exited_ = false;
};

hfv::dds::ParticipantOptions Options(int domain, const char* clock_mode) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = domain;
  o.name = "hfv-force-test";
  o.clock_mode = clock_mode;
  return o;
}

// The true wrench of the profile at sample k (1 ms each): free, a ramp to 0.5 N over 10 ticks, a hold, a small
// lateral force and torque, and a NaN in f_x at tick 30, sample 5.
Wrench Profile(int tick, int i) {
  const double t = (tick * 33 + i) * 1e-3;
  const double ramp_start = 10 * 0.033, ramp_end = 20 * 0.033;
  const double fz = t < ramp_start ? 0.0 : t < ramp_end ? 0.5 * (t - ramp_start) / (ramp_end - ramp_start) : 0.5;
  Wrench w;
  w << 0.1 * fz, -0.05 * fz, fz, 0.002 * fz, 0.0, -0.001 * fz;
  if (tick == 30 && i == 5) w[0] = std::nan("");
  return w;
}

void FillRaw(msg::RawWrench& raw, int tick, double fz_offset, bool with_profile) {
  hfv::dds::Stamp(raw, static_cast<uint64_t>(tick), tick * 33 * kMs, "S");
  raw.first_sample_ns(tick * 33 * kMs);
  raw.sample_period_s(1e-3);
  raw.count(33);
  for (int i = 0; i < 33; ++i) {
    Wrench w = with_profile ? Profile(tick, i) : Wrench::Zero();
    w[2] += fz_offset;
    for (int a = 0; a < 3; ++a) {
      raw.samples()[i].force_n()[a] = w[a];
      raw.samples()[i].torque_nm()[a] = w[3 + a];
    }
  }
}

// The library's prediction of one tick (the same steps as hfv-force: every sample, then a report at the last).
hfv::force::ConditionedWrench Predict(hfv::force::ForceChain& chain, const msg::RawWrench& raw) {
  for (uint32_t i = 0; i < raw.count(); ++i) {
    const auto& s = raw.samples()[i];
    Wrench w;
    w << s.force_n()[0], s.force_n()[1], s.force_n()[2], s.torque_nm()[0], s.torque_nm()[1], s.torque_nm()[2];
    chain.PushTrue(w, raw.first_sample_ns() + i * kMs);
  }
  return chain.Report(raw.first_sample_ns() + (raw.count() - 1) * kMs);
}

bool WaitHeartbeat(hfv::dds::Reader<msg::HeartbeatPubSubType>& hb, uint32_t state, std::chrono::milliseconds timeout) {
  msg::Heartbeat h;
  return hb.PopUntil(
      h, [&](const msg::Heartbeat& m) { return std::string(m.service().data()) == "force" && m.state() == state; },
      timeout);
}

TEST(ForceService, LockstepTicksComeBackFilteredAsTheLibraryPredicts) {
  const int domain = g_domain;
  Service force({"--config", kConfig, "--domain", std::to_string(domain), "--clock", "lockstep",
                 "--startup-timeout", "60"},
                "lockstep.log");
  ASSERT_GT(force.pid(), 0);
  hfv::dds::Participant p(Options(domain, "lockstep"));
  hfv::dds::Writer<msg::RawWrenchPubSubType> raw_writer(p, topics::kRawWrench, "lockstep.sensor");
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> cf_reader(p, topics::kMeasuredCf, "lockstep.sensor", 64);
  hfv::dds::Reader<msg::HeartbeatPubSubType> hb_reader(p, topics::kHeartbeat, "lockstep.status", 64);
  hfv::dds::Writer<msg::ForceTarePubSubType> tare_writer(p, topics::kForceTare, "lockstep.state");
  ASSERT_TRUE(raw_writer.WaitForMatched(1, 30s)) << force.Log();
  ASSERT_TRUE(cf_reader.WaitForMatched(1, 30s)) << force.Log();
  ASSERT_TRUE(tare_writer.WaitForMatched(1, 30s)) << force.Log();
  // ACTIVE: hfv-force's reader has matched this writer and its writer this reader (its handshake).
  ASSERT_TRUE(WaitHeartbeat(hb_reader, msg::SERVICE_ACTIVE, 30s)) << force.Log();

  const auto system = hfv::config::LoadSystemConfig(kConfig);
  hfv::force::ForceChain predicted(hfv::model::MakeForceChainParams(system));
  const double sigma_filtered = 0.0055 * 5;  // 5 x the filtered noise (0.03 N x 0.183, force_test)
  const int tare_tick = 200 / 33;            // the 200th sample (index 199) is in tick 6

  auto raw = std::make_unique<msg::RawWrench>();
  msg::FilteredWrench got;
  std::regex tare_line(R"(tare request 7 \(stamped tick (\d+)\) starts at tick (\d+))");
  int tare_started = -1;
  for (int tick = 0; tick < 70; ++tick) {
    SCOPED_TRACE("tick " + std::to_string(tick));
    // Ticks 40..: the sensor's bias "drifts" by 0.04 N on f_z (below the 0.1 N contact threshold), and a tare is
    // requested, stamped tick 39.
    const bool drift = tick >= 40;
    FillRaw(*raw, tick, drift ? 0.04 : 0.0, tick < 40);
    ASSERT_TRUE(raw_writer.Write(*raw));
    ASSERT_TRUE(cf_reader.PopWait(got, 10s)) << "no measured_cf for tick " << tick << "\n" << force.Log();
    ASSERT_EQ(got.header().tick(), static_cast<uint64_t>(tick));
    EXPECT_EQ(hfv::dds::FrameId(got.header()), "S");
    EXPECT_EQ(got.header().stamp_ns(), raw->header().stamp_ns());
    EXPECT_EQ(got.samples(), 33u);

    if (tare_started < 0 && tick >= 40) {
      std::smatch m;
      const std::string log = force.Log();
      if (std::regex_search(log, m, tare_line)) {
        EXPECT_EQ(m[1], "39");
        tare_started = std::stoi(m[2]);
        ASSERT_EQ(tare_started, tick) << "a started tare is logged while its first tick is processed";
        predicted.RequestTare();
      }
    }
    const auto want = Predict(predicted, *raw);
    for (int a = 0; a < 3; ++a) {
      EXPECT_EQ(got.force_n()[a], want.wrench[a]) << "axis " << a;
      EXPECT_EQ(got.torque_nm()[a], want.wrench[3 + a]) << "axis " << a;
      EXPECT_EQ(got.bias_force_n()[a], want.bias[a]) << "axis " << a;
    }
    EXPECT_EQ(got.health_flags(), want.health_flags);
    EXPECT_EQ(got.healthy(), want.healthy);
    EXPECT_EQ(got.in_contact(), want.in_contact);
    for (int a = 0; a < 3; ++a) EXPECT_TRUE(std::isfinite(got.force_n()[a]));

    // What the chain must do, independently of the library's prediction.
    if (tick < tare_tick) {
      EXPECT_TRUE(got.health_flags() & msg::kForceHealthNotTared);
      EXPECT_FALSE(got.healthy());
    } else {
      EXPECT_FALSE(got.health_flags() & msg::kForceHealthNotTared);
    }
    if (tick >= tare_tick && tick < 40) {
      const double bias_fz = system.force_sensor().bias(2);
      EXPECT_NEAR(got.bias_force_n()[2], bias_fz, 4 * 0.03 / std::sqrt(200.0));
    }
    if (tick >= tare_tick && tick < 10) {
      EXPECT_FALSE(got.in_contact());
      EXPECT_NEAR(got.force_n()[2], 0.0, sigma_filtered);
    }
    if (tick >= 22 && tick < 40) {
      EXPECT_TRUE(got.in_contact());
      EXPECT_NEAR(got.force_n()[2], 0.5, sigma_filtered);
    }
    if (tick == 30) {
      EXPECT_EQ(got.health_flags(), msg::kForceHealthNaN);
      EXPECT_FALSE(got.healthy());
    } else if (tick >= tare_tick && tick < 40) {
      EXPECT_EQ(got.health_flags(), 0u);
      EXPECT_TRUE(got.healthy());
    }
    if (tick == 39) {
      msg::ForceTare tare;
      hfv::dds::Stamp(tare, 39, raw->header().stamp_ns());
      tare.request_id(7);
      ASSERT_TRUE(tare_writer.Write(tare));
    }
  }
  // The re-tare (200 samples once free) picked up the drift: output back at zero, bias up by 0.04 N.
  ASSERT_GE(tare_started, 40) << "the tare request never started\n" << force.Log();
  EXPECT_NEAR(got.bias_force_n()[2], system.force_sensor().bias(2) + 0.04, 4 * 0.03 / std::sqrt(200.0) + 0.005);
  EXPECT_NEAR(got.force_n()[2], 0.0, sigma_filtered);
  EXPECT_EQ(got.health_flags(), 0u);
  std::printf("tare request applied at tick %d; final bias f_z %.4f N, f_z %.4f N\n", tare_started,
              got.bias_force_n()[2], got.force_n()[2]);

  force.Signal(SIGTERM);
  int status = 0;
  ASSERT_TRUE(force.WaitExit(10s, &status)) << "no exit 10 s after SIGTERM\n" << force.Log();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << force.Log();
  EXPECT_NE(force.Log().find("stopping after 70 outputs (1 non-finite readings"), std::string::npos) << force.Log();
}

TEST(ForceService, RealtimePublishesStaleWhenInputStops) {
  const int domain = g_domain + 1;
  Service force({"--config", kConfig, "--domain", std::to_string(domain), "--clock", "realtime"}, "realtime.log");
  ASSERT_GT(force.pid(), 0);
  hfv::dds::Participant p(Options(domain, "realtime"));
  hfv::dds::Writer<msg::RawWrenchPubSubType> raw_writer(p, topics::kRawWrench, "realtime.sensor");
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> cf_reader(p, topics::kMeasuredCf, "realtime.sensor", 256);
  ASSERT_TRUE(raw_writer.WaitForMatched(1, 30s)) << force.Log();
  ASSERT_TRUE(cf_reader.WaitForMatched(1, 30s)) << force.Log();

  auto raw = std::make_unique<msg::RawWrench>();
  msg::FilteredWrench got;
  auto fresh = [](const msg::FilteredWrench& m) { return (m.health_flags() & msg::kForceHealthStale) == 0; };
  auto stale = [](const msg::FilteredWrench& m) {
    return (m.health_flags() & msg::kForceHealthStale) != 0 && !m.healthy();
  };
  // Batches of 33 samples until an output comes back fresh (best effort, volatile: the first batches may be
  // sent before hfv-force's reader has matched).
  bool saw_fresh = false;
  int tick = 0;
  for (; tick < 300 && !saw_fresh; ++tick) {
    FillRaw(*raw, tick, 0.0, false);  // sample times continue tick after tick (hfv-force judges lateness by arrival)
    ASSERT_TRUE(raw_writer.Write(*raw));
    saw_fresh = cf_reader.PopUntil(got, fresh, 33ms);
  }
  ASSERT_TRUE(saw_fresh) << "no fresh output while input flowed\n" << force.Log();
  const uint64_t fresh_tick = got.header().tick();
  EXPECT_LE(static_cast<uint64_t>(tick - 1) - fresh_tick, 1u);

  // Input stops: outputs keep coming, flagged stale and unhealthy, repeated rather than once.
  ASSERT_TRUE(cf_reader.PopUntil(got, stale, 2s)) << "silent or never stale after input stopped\n" << force.Log();
  EXPECT_GE(got.header().tick(), fresh_tick) << "the stale output keeps the last tick";
  EXPECT_LT(got.header().tick(), static_cast<uint64_t>(tick));
  int repeated = 0;
  const auto until = std::chrono::steady_clock::now() + 300ms;
  while (std::chrono::steady_clock::now() < until) {
    if (cf_reader.PopWait(got, 50ms) && stale(got)) ++repeated;
  }
  EXPECT_GE(repeated, 5) << "stale outputs in 300 ms (published every stale_timeout_s = 10 ms)";
  std::printf("stale outputs in 300 ms after the input stopped: %d\n", repeated);

  // Input resumes: fresh again.
  bool fresh_again = false;
  for (int k = 0; k < 100 && !fresh_again; ++k, ++tick) {
    FillRaw(*raw, tick, 0.0, false);
    ASSERT_TRUE(raw_writer.Write(*raw));
    fresh_again = cf_reader.PopUntil(got, fresh, 33ms);
  }
  EXPECT_TRUE(fresh_again) << force.Log();

  force.Signal(SIGINT);
  int status = 0;
  ASSERT_TRUE(force.WaitExit(10s, &status)) << force.Log();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << force.Log();
}

TEST(ForceService, BadConfigExitsNonZeroNamingTheField) {
  const std::string text = ReadFile(kConfig);
  struct Case {
    const char* from;
    const char* to;
    const char* field;
  };
  for (const Case& c : {Case{"filter_cutoff_hz: 15 ", "filter_cutoff_hz: 600 ", "force_sensor.filter_cutoff_hz"},
                        Case{"stuck_window_s: 0.02 ", "stuck_window_s: 0.001 ", "force_sensor.stuck_window_s"}}) {
    SCOPED_TRACE(c.field);
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << "default config changed: no '" << c.from << "'";
    std::string bad = text;
    bad.replace(at, std::strlen(c.from), c.to);
    const std::string path = g_tmp + "/bad.pbtxt";
    std::ofstream(path) << bad;
    Service force({"--config", path, "--domain", std::to_string(g_domain + 2)}, "bad_config.log");
    int status = 0;
    ASSERT_TRUE(force.WaitExit(20s, &status)) << force.Log();
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1) << "status " << status;
    EXPECT_NE(force.Log().find(c.field), std::string::npos) << force.Log();
    EXPECT_NE(force.Log().find(path), std::string::npos) << "the file is named\n" << force.Log();
  }
}

TEST(ForceService, SigtermDuringTheStartupHandshakeExitsZero) {
  const int domain = g_domain + 3;
  hfv::dds::Participant p(Options(domain, "lockstep"));
  hfv::dds::Reader<msg::HeartbeatPubSubType> hb_reader(p, topics::kHeartbeat, "lockstep.status", 64);
  Service force({"--config", kConfig, "--domain", std::to_string(domain), "--clock", "lockstep"}, "startup.log");
  ASSERT_TRUE(hb_reader.WaitForMatched(1, 30s)) << force.Log();
  ASSERT_TRUE(WaitHeartbeat(hb_reader, msg::SERVICE_STARTING, 10s)) << "no STARTING heartbeat\n" << force.Log();
  ASSERT_TRUE(force.WaitLog("waiting for: a writer of PSM1/raw_cf", 20s)) << force.Log();
  EXPECT_EQ(force.Log().find("ready"), std::string::npos) << "ready without peers\n" << force.Log();
  force.Signal(SIGTERM);
  int status = 0;
  ASSERT_TRUE(force.WaitExit(10s, &status)) << force.Log();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << force.Log();
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--domain") == 0 && i + 1 < argc) g_domain = std::atoi(argv[++i]);
    if (std::strcmp(argv[i], "--force-bin") == 0 && i + 1 < argc) g_force_bin = argv[++i];
  }
  if (g_force_bin.empty() || access(g_force_bin.c_str(), X_OK) != 0) {
    std::fprintf(stderr, "force_service_test: --force-bin PATH to the hfv-force binary is required\n");
    return 2;
  }
  char dir[] = "/tmp/hfv_force_test.XXXXXX";
  if (mkdtemp(dir) == nullptr) return 2;
  g_tmp = dir;
  std::printf("logs in %s\n", g_tmp.c_str());
  const int rc = RUN_ALL_TESTS();
  if (rc == 0) {  // keep the logs of a failed run
    for (const char* f : {"lockstep.log", "realtime.log", "bad_config.log", "bad.pbtxt", "startup.log"}) {
      std::remove((g_tmp + "/" + f).c_str());
    }
    rmdir(g_tmp.c_str());
  }
  return rc;
}
