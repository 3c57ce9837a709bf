// hfv-sim as a process over real DDS (docs/METHOD.md §Tick, §Safety, §Tests): the test plays the IK (and the awaited
// service), starts the real hfv-sim binary inside the test's network namespace, and checks
// - lockstep: every tick's state arrives once, in order, with its tick; the command of tick n is applied;
//   pressing 2 mm into the 500 N/m skin gives 1 N of true and raw normal force; the image of every tick arrives;
// - lockstep determinism: two runs of the same command sequence give bit-identical joint trajectories,
//   wrenches and images;
// - a NaN command is rejected, counted in hfv/sim_status, and never moves the arm;
// - the lockstep wall timeout: when commands stop, the sim advances without them, the watchdog hold begins at
//   the configured bound of sim time, the arm comes to rest and stays; a new command ends the hold;
// - realtime mode runs and stops cleanly (its rates are printed, not asserted);
// - a bad config exits 1 naming the field; SIGTERM exits 0.
// Usage: sim_process_test --domain N --sim PATH (ctest passes both).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "child_process.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "service/heartbeat.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

int g_domain = 50;
std::string g_sim;

/// configs/default.pbtxt with `from` replaced by `to` (each must occur), written to a temporary file.
std::string ConfigWith(const std::vector<std::pair<std::string, std::string>>& edits, const std::string& name) {
  std::string text = ReadFile("configs/default.pbtxt");
  for (const auto& [from, to] : edits) {
    const size_t at = text.find(from);
    if (at == std::string::npos) throw std::runtime_error("config edit: '" + from + "' not found");
    text.replace(at, from.size(), to);
  }
  const std::string path = "/tmp/hfv_sim_test_" + std::to_string(getpid()) + "_" + name + ".pbtxt";
  std::ofstream(path) << text;
  return path;
}

uint64_t Fnv1a(const uint8_t* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ data[i]) * 1099511628211ull;
  return h;
}

/// The test's side of the wire: plays "ik" (joint commands, heartbeat) and records what the sim publishes.
struct Rig {
  explicit Rig(const std::string& clock_mode)
      : participant(Options(clock_mode)),
        heartbeat(participant, "test-ik"),
        command(participant, topics::kServoJp),
        js(participant, topics::kMeasuredJs, 1 << 16),
        wrench(participant, topics::kRawWrench, 4096),
        truth(participant, topics::kGroundTruth, 4096),
        status(participant, topics::kSimStatus, 4096),
        image(participant, topics::kImage,
              [this](const msg::CameraImage& m, const hfv::dds::ReceiveInfo&) {
                std::lock_guard<std::mutex> lock(image_mutex);
                image_ticks.push_back(m.header().tick());
                image_hashes.push_back(Fnv1a(m.data().data(), static_cast<size_t>(m.height()) * m.step()));
                image_ok = image_ok && m.width() == 640 && m.height() == 480 && m.step() == 1920 &&
                           m.encoding() == msg::ENCODING_RGB8;
              }) {}

  static hfv::dds::ParticipantOptions Options(const std::string& clock_mode) {
    hfv::dds::ParticipantOptions o;
    o.domain_id = g_domain;
    o.clock_mode = clock_mode;
    o.name = "sim_process_test";
    return o;
  }

  /// What a lockstep service does before tick 0: heartbeat STARTING until its endpoints matched the sim's,
  /// then ACTIVE, repeated until the sim's first state arrives (its heartbeat reader may match later than the
  /// command and state endpoints). Leaves the tick-0 joint state queued.
  void AnnounceReady() {
    auto all_matched = [&] {
      return command.counters().matched >= 1 && js.counters().matched >= 1 && wrench.counters().matched >= 1 &&
             truth.counters().matched >= 1 && status.counters().matched >= 1 && image.counters().matched >= 1;
    };
    for (int i = 0; i < 400 && !all_matched(); ++i) {
      heartbeat.Publish(0, 0, msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
      std::this_thread::sleep_for(25ms);
    }
    for (int i = 0; i < 400 && js.Queued() == 0; ++i) {
      heartbeat.Publish(0, 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
      std::this_thread::sleep_for(50ms);
    }
  }

  size_t ImageCount() {
    std::lock_guard<std::mutex> lock(image_mutex);
    return image_ticks.size();
  }

  void SendCommand(uint64_t tick, const double q[7], bool hold = false) {
    msg::JointCommand c;
    hfv::dds::Stamp(c, tick, 0, "");
    for (int i = 0; i < 7; ++i) c.position()[i] = q[i];
    c.hold(hold);
    command.Write(c);
  }

  hfv::dds::Participant participant;
  hfv::service::HeartbeatPublisher heartbeat;
  hfv::dds::Writer<msg::JointCommandPubSubType> command;
  hfv::dds::Reader<msg::JointStatePubSubType> js;
  hfv::dds::Reader<msg::RawWrenchPubSubType> wrench;
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth;
  hfv::dds::Reader<msg::SimStatusPubSubType> status;
  std::mutex image_mutex;
  std::vector<uint64_t> image_ticks;
  std::vector<uint64_t> image_hashes;
  bool image_ok = true;
  hfv::dds::LoanReader<msg::CameraImagePubSubType> image;
};

std::vector<std::string> SimArgs(const std::string& config, const std::string& clock, int64_t max_ticks) {
  std::vector<std::string> a{g_sim, "--config", config, "--domain", std::to_string(g_domain), "--clock", clock,
                             "--await", "test-ik"};
  if (max_ticks >= 0) {
    a.push_back("--max-ticks");
    a.push_back(std::to_string(max_ticks));
  }
  return a;
}

/// Home (config home.joint_positions) and a press: the insertion ramps from home down to 2 mm below the
/// middle spot's surface (touchdown at 0.1463 m, default.pbtxt) at 0.5 mm per tick, then holds.
void ScriptedCommand(uint64_t tick, double q[7]) {
  const double home = 0.1163, target = 0.1463 + 0.002;
  for (int i = 0; i < 7; ++i) q[i] = 0.0;
  q[2] = std::min(target, home + 0.0005 * static_cast<double>(tick));
  q[0] = 0.0;
}

struct RunRecord {
  std::vector<msg::JointState> js;
  std::vector<msg::RawWrench> wrench;
  std::vector<msg::GroundTruth> truth;
  msg::SimStatus last_status;
  std::vector<uint64_t> image_ticks, image_hashes;
  bool image_ok = false;
  int exit_code = -1;
  std::string log;  // the sim's stderr
};

/// Lockstep run of `ticks` ticks driven by ScriptedCommand; at tick `nan_tick` a NaN command is sent first
/// (the sim rejects it and keeps waiting for a usable command of that tick... it is the tick's command, so
/// the tick runs without a new target).
RunRecord LockstepRun(int ticks, int nan_tick) {
  RunRecord run;
  Rig rig("lockstep");
  const std::string log = "/tmp/hfv_sim_test_" + std::to_string(getpid()) + "_run.log";
  std::remove(log.c_str());
  ChildProcess sim(SimArgs("configs/default.pbtxt", "lockstep", ticks), log);
  // Our heartbeat says we are ready once our endpoints matched the sim's.
  rig.AnnounceReady();
  for (int n = 0; n <= ticks; ++n) {
    msg::JointState js;
    if (!rig.js.PopUntil(js, [&](const msg::JointState& m) { return m.header().tick() >= static_cast<uint64_t>(n); },
                         20000ms)) {
      ADD_FAILURE() << "no joint state for tick " << n;
      return run;
    }
    EXPECT_EQ(js.header().tick(), static_cast<uint64_t>(n)) << "a tick was skipped";
    run.js.push_back(js);
    // Like hfv-camera in the loop, wait for the tick's image before answering (the sim does not wait for the
    // image itself; without this it could run more than the image history ahead of a slow reader).
    for (int i = 0; i < 2000 && rig.ImageCount() <= static_cast<size_t>(n); ++i) std::this_thread::sleep_for(1ms);
    if (n == ticks) break;
    double q[7];
    ScriptedCommand(static_cast<uint64_t>(n), q);
    if (n == nan_tick) {
      double bad[7];
      std::copy(q, q + 7, bad);
      bad[0] = std::nan("");
      rig.SendCommand(static_cast<uint64_t>(n), bad);
    } else {
      rig.SendCommand(static_cast<uint64_t>(n), q);
    }
    rig.heartbeat.Publish(static_cast<uint64_t>(n), 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
  }
  run.exit_code = sim.Wait(10000ms);
  run.log = ReadFile(log);
  std::this_thread::sleep_for(200ms);  // let the last samples land
  msg::RawWrench w;
  while (rig.wrench.Pop(w)) run.wrench.push_back(w);
  msg::GroundTruth t;
  while (rig.truth.Pop(t)) run.truth.push_back(t);
  msg::SimStatus s;
  while (rig.status.Pop(s)) run.last_status = s;
  std::lock_guard<std::mutex> lock(rig.image_mutex);
  run.image_ticks = rig.image_ticks;
  run.image_hashes = rig.image_hashes;
  run.image_ok = rig.image_ok;
  return run;
}

TEST(SimProcess, LockstepTicksPressAndDeterminism) {
  const int kTicks = 100, kNanTick = 10;
  const RunRecord a = LockstepRun(kTicks, kNanTick);
  ASSERT_EQ(a.exit_code, 0);
  EXPECT_EQ(a.log.find("comes from two participants"), std::string::npos) << a.log;
  ASSERT_EQ(a.js.size(), static_cast<size_t>(kTicks + 1));
  ASSERT_EQ(a.wrench.size(), static_cast<size_t>(kTicks + 1));
  ASSERT_EQ(a.truth.size(), static_cast<size_t>(kTicks + 1));
  for (int n = 0; n <= kTicks; ++n) {
    EXPECT_EQ(a.wrench[n].header().tick(), static_cast<uint64_t>(n));
    EXPECT_EQ(a.truth[n].header().tick(), static_cast<uint64_t>(n));
    EXPECT_EQ(a.wrench[n].count(), n == 0 ? 0u : 33u);
    EXPECT_EQ(a.truth[n].sample_count(), n == 0 ? 0u : 33u);
  }
  // Every tick's image, in order.
  ASSERT_EQ(a.image_ticks.size(), static_cast<size_t>(kTicks + 1));
  for (int n = 0; n <= kTicks; ++n) EXPECT_EQ(a.image_ticks[n], static_cast<uint64_t>(n));
  EXPECT_TRUE(a.image_ok);

  // The NaN command was rejected and counted; the arm did not move in yaw (it was never commanded to).
  EXPECT_EQ(a.last_status.commands_rejected_non_finite(), 1u);
  EXPECT_EQ(a.last_status.commands_accepted(), static_cast<uint64_t>(kTicks - 1));
  for (const auto& js : a.js) EXPECT_LT(std::abs(js.position()[0]), 1e-6);
  EXPECT_FALSE(a.last_status.holding());

  // Command of tick n applied: the insertion follows the script (within the servo lag).
  EXPECT_NEAR(a.js[40].position()[2], 0.1163 + 0.0005 * 39, 1.5e-3);
  // Pressing 2 mm into the 500 N/m skin: F = k x = 1 N, true and raw (the tool is vertical, f_z > 0).
  const msg::GroundTruth& end = a.truth.back();
  std::printf("[press] penetration %.4f mm, true normal force %.4f N, raw f_z %.4f N\n", 1e3 * end.penetration_m(),
              end.normal_force_n(), a.wrench.back().samples()[32].force_n()[2]);
  EXPECT_NEAR(end.penetration_m(), 0.002, 0.0001);
  EXPECT_NEAR(end.normal_force_n(), 500.0 * end.penetration_m(), 0.05 * 500.0 * end.penetration_m());
  EXPECT_NEAR(a.wrench.back().samples()[32].force_n()[2], end.normal_force_n(), 0.05 * end.normal_force_n());

  // Determinism: a second run gives bit-identical joint trajectories, wrenches and images.
  const RunRecord b = LockstepRun(kTicks, kNanTick);
  ASSERT_EQ(b.exit_code, 0);
  ASSERT_EQ(b.js.size(), a.js.size());
  ASSERT_EQ(b.wrench.size(), a.wrench.size());
  for (size_t n = 0; n < a.js.size(); ++n) {
    EXPECT_EQ(0, std::memcmp(a.js[n].position().data(), b.js[n].position().data(), sizeof(double) * 7)) << n;
    EXPECT_EQ(0, std::memcmp(a.js[n].velocity().data(), b.js[n].velocity().data(), sizeof(double) * 7)) << n;
    EXPECT_EQ(0, std::memcmp(a.wrench[n].samples().data(), b.wrench[n].samples().data(),
                             sizeof(msg::WrenchSample) * a.wrench[n].count()))
        << n;
  }
  EXPECT_EQ(a.image_hashes, b.image_hashes);
}

TEST(SimProcess, LockstepTimeoutHoldsAtTheWatchdogBoundAndANewCommandEndsIt) {
  const std::string config = ConfigWith({{"lockstep_wall_timeout_s: 10", "lockstep_wall_timeout_s: 5"}}, "timeout");
  Rig rig("lockstep");
  ChildProcess sim(SimArgs(config, "lockstep", -1));
  rig.AnnounceReady();
  // Commands for ticks 0..29 (moving down), then silence.
  const int kLastCommandTick = 29;
  for (int n = 0; n <= kLastCommandTick; ++n) {
    msg::JointState js;
    ASSERT_TRUE(rig.js.PopUntil(js, [&](const msg::JointState& m) { return m.header().tick() >= uint64_t(n); },
                                20000ms));
    double q[7];
    ScriptedCommand(static_cast<uint64_t>(n), q);
    rig.SendCommand(static_cast<uint64_t>(n), q);
  }
  const double last_command_s = kLastCommandTick * 0.033;
  // The sim waits 5 s of wall time at tick 30, then advances at wall pace: wait for a hold in its status.
  msg::SimStatus s;
  ASSERT_TRUE(rig.status.PopUntil(s, [](const msg::SimStatus& m) { return m.holding(); }, 20000ms));
  EXPECT_EQ(s.hold_cause(), msg::SIM_HOLD_LOCKSTEP_TIMEOUT);
  EXPECT_GE(s.lockstep_timeouts(), 1u);
  const double hold_s = s.hold_started_ns() * 1e-9;
  std::printf("[timeout] last command at %.3f s, hold began at %.4f s of sim time (tick %llu)\n", last_command_s,
              hold_s, static_cast<unsigned long long>(s.header().tick()));
  EXPECT_GE(hold_s, last_command_s + 0.1 - 1e-9);
  EXPECT_LE(hold_s, last_command_s + 0.1 + 0.001 + 1e-9);
  // A few ticks later the arm is at rest at the latched pose and stays there.
  msg::JointState js;
  const uint64_t settle_tick = s.header().tick() + 2;
  ASSERT_TRUE(rig.js.PopUntil(js, [&](const msg::JointState& m) { return m.header().tick() >= settle_tick; }, 5000ms));
  const msg::JointState at_rest = js;
  double max_speed = 0.0;
  for (int i = 0; i < 6; ++i) max_speed = std::max(max_speed, std::abs(js.velocity()[i]));
  EXPECT_LT(max_speed, 1e-3);
  ASSERT_TRUE(rig.js.PopUntil(js, [&](const msg::JointState& m) { return m.header().tick() >= settle_tick + 5; },
                              5000ms));
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(js.position()[i], at_rest.position()[i], 1e-6);
  // A command for the current tick ends the hold.
  double q[7];
  for (int i = 0; i < 7; ++i) q[i] = js.position()[i];
  rig.SendCommand(js.header().tick(), q);
  ASSERT_TRUE(rig.status.PopUntil(
      s, [&](const msg::SimStatus& m) { return m.header().tick() > js.header().tick() && !m.holding(); }, 5000ms));
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0);
}

TEST(SimProcess, RealtimeRunsPublishesAndStops) {
  Rig rig("realtime");
  ChildProcess sim(SimArgs("configs/default.pbtxt", "realtime", 90));
  const auto start = std::chrono::steady_clock::now();
  double q[7];
  ScriptedCommand(0, q);
  int commands = 0;
  while (sim.Wait(1ms) < 0 && std::chrono::steady_clock::now() - start < 20s) {
    rig.SendCommand(0, q);  // realtime: the newest command wins, ticks are not matched
    ++commands;
    std::this_thread::sleep_for(33ms);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(sim.Wait(100ms), 0);
  std::this_thread::sleep_for(100ms);
  size_t js_n = 0, wrench_n = 0;
  msg::JointState js;
  uint64_t last_tick = 0;
  while (rig.js.Pop(js)) {
    ++js_n;
    last_tick = js.header().tick();
  }
  msg::RawWrench w;
  while (rig.wrench.Pop(w)) ++wrench_n;
  size_t images = 0;
  {
    std::lock_guard<std::mutex> lock(rig.image_mutex);
    images = rig.image_ticks.size();
  }
  std::printf("[realtime] %.2f s wall (incl. discovery): %zu joint states, %zu wrench batches, %zu images, last "
              "tick %llu\n",
              wall, js_n, wrench_n, images, static_cast<unsigned long long>(last_tick));
  // Nothing about rates is asserted (docs/METHOD.md §Tests); that it ran and published is.
  EXPECT_GT(js_n, 100u);
  EXPECT_GT(wrench_n, 10u);
  EXPECT_GT(images, 5u);
}

// The awaited heartbeat "test-ik" from a second participant (rigs_test's two observers in one rig did this under
// one name, and the second sim started before its own observer was ready): the sim says so before tick 0.
TEST(SimProcess, LockstepStartSaysWhenAnAwaitedHeartbeatComesFromTwoParticipants) {
  const std::string log = "/tmp/hfv_sim_test_" + std::to_string(getpid()) + "_twin.log";
  std::remove(log.c_str());
  Rig rig("lockstep");
  hfv::dds::Participant other(Rig::Options("lockstep"));
  hfv::service::HeartbeatPublisher twin(other, "test-ik");
  ChildProcess sim(SimArgs("configs/default.pbtxt", "lockstep", -1), log);
  const std::string said = "the heartbeat 'test-ik' comes from two participants";
  bool found = false;
  for (int i = 0; i < 400 && !found; ++i) {
    rig.heartbeat.Publish(0, 0, msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
    twin.Publish(0, 0, msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
    std::this_thread::sleep_for(50ms);
    found = ReadFile(log).find(said) != std::string::npos;
  }
  EXPECT_TRUE(found) << ReadFile(log);
  ASSERT_EQ(sim.Wait(1ms), -1) << "the sim is still at its start gate";
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0);
}

TEST(SimProcess, BadConfigExitsOneNamingTheFieldAndSigtermExitsZero) {
  const std::string bad = ConfigWith({{"stiffness_n_per_m: 500", "stiffness_n_per_m: 50"}}, "bad");
  const std::string log = "/tmp/hfv_sim_test_" + std::to_string(getpid()) + "_bad.log";
  std::remove(log.c_str());
  {
    ChildProcess sim(SimArgs(bad, "lockstep", 10), log);
    EXPECT_EQ(sim.Wait(20000ms), 1);
  }
  const std::string err = ReadFile(log);
  EXPECT_NE(err.find("skin.stiffness_n_per_m"), std::string::npos) << err;
  ChildProcess sim(SimArgs("configs/default.pbtxt", "lockstep", -1));
  std::this_thread::sleep_for(1500ms);  // running (waiting for test-ik at its start gate)
  ASSERT_EQ(sim.Wait(1ms), -1);
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--sim", &g_sim}},
                                   "sim_process_test --domain N --sim PATH")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
