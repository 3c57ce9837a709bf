// hfv-sim as a process over real DDS (docs/METHOD.md §Tick, §Safety, §Tests): the test plays the IK (and the awaited
// service), starts the real hfv-sim binary inside the test's network namespace, and checks
// - lockstep: every tick's state arrives once, in order, with its tick; the command of tick n is applied;
//   pressing 2 mm into the 500 N/m skin gives 1 N of true and raw normal force; the image of every tick arrives;
// - lockstep determinism: two runs of the same command sequence give bit-identical joint trajectories,
//   wrenches and images;
// - a NaN command is rejected, counted in hfv/sim_status, and never moves the arm;
// - the lockstep wall timeout: when commands stop, the sim advances without them, the watchdog hold begins at
//   the configured bound of sim time, the arm comes to rest and stays; a new command ends the hold;
// - the endoscope, commanded on ECM/servo_jp in lockstep: its yaw follows at its velocity cap, exactly one cap x
//   tick a tick; non-finite and out-of-limit commands are refused and move nothing; ECM/measured_cp is FK of
//   ECM/measured_js; the ground truth's landmark centres in C follow the camera's pose, and so do the rendered
//   end-effector blobs; once its writer is gone the ECM's watchdog holds it where it is;
// - realtime mode runs and stops cleanly (its rates are printed, not asserted);
// - a bad config exits 1 naming the field; SIGTERM exits 0.
// Usage: sim_process_test --domain N --sim PATH (ctest passes both).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <array>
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
#include "model/model.hpp"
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

/// The centroid (u, v) [px] and count of the pixels of the end-effector landmarks' blue (30, 80, 255), shaded.
std::array<double, 3> BlueCentroid(const msg::CameraImage& m) {
  double su = 0.0, sv = 0.0, n = 0.0;
  for (uint32_t v = 0; v < m.height(); ++v) {
    const uint8_t* row = m.data().data() + static_cast<size_t>(v) * m.step();
    for (uint32_t u = 0; u < m.width(); ++u) {
      const int r = row[3 * u], g = row[3 * u + 1], b = row[3 * u + 2];
      if (b > 120 && b > r + 80 && b > g + 60) {
        su += u;
        sv += v;
        n += 1.0;
      }
    }
  }
  return {n > 0 ? su / n : 0.0, n > 0 ? sv / n : 0.0, n};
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
                image_blue.push_back(BlueCentroid(m));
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
  std::vector<std::array<double, 3>> image_blue;  // per image: BlueCentroid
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

/// The pose of a CartesianPose sample.
hfv::frames::Pose PoseOf(const msg::CartesianPose& m) {
  hfv::frames::Pose X = hfv::frames::Pose::Identity();
  const auto& p = m.position_m();
  const auto& q = m.orientation_xyzw();
  X.linear() = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix();
  X.translation() = hfv::frames::Vec3(p[0], p[1], p[2]);
  return X;
}

TEST(SimProcess, LockstepEcmFollowsItsCapMovesTheCameraRefusesBadCommandsAndHoldsWhenTheyStop) {
  const hfv::model::Scene scene = hfv::model::LoadScene("configs/default.pbtxt");
  const double kTick = 0.033, kYawCap = scene.ecm.VelocityLimits()[0];
  ASSERT_EQ(kYawCap, 1.0);
  const std::string log = "/tmp/hfv_sim_test_" + std::to_string(getpid()) + "_ecm.log";
  std::remove(log.c_str());
  Rig rig("lockstep");
  auto ecm_command =
      std::make_unique<hfv::dds::Writer<msg::JointCommandPubSubType>>(rig.participant, topics::kEcmServoJp);
  hfv::dds::Reader<msg::JointStatePubSubType> ecm_js(rig.participant, topics::kEcmMeasuredJs, 4096);
  hfv::dds::Reader<msg::CartesianPosePubSubType> ecm_cp(rig.participant, topics::kEcmMeasuredCp, 4096);
  const int kTicks = 45;
  ChildProcess sim(SimArgs("configs/default.pbtxt", "lockstep", kTicks), log);
  for (int i = 0; i < 400 && (ecm_command->counters().matched < 1 || ecm_js.counters().matched < 1 ||
                              ecm_cp.counters().matched < 1);
       ++i) {
    std::this_thread::sleep_for(25ms);
  }
  ASSERT_GE(ecm_command->counters().matched.load(), 1u);
  rig.AnnounceReady();
  // The script, per tick n (the PSM holds its home pose throughout):
  //   0..4 the ECM's own held joints; 5 a NaN yaw; 6 an insertion beyond its limit (0.3 > 0.255 m);
  //   7..9 the yaw 1.4 cap x tick ahead of the measured yaw (reachable only at the cap; the step cap is 1.5);
  //   10..11 the last target again; 12 on: no ECM writer (deleted before tick 12's PSM command).
  const int kNan = 5, kOutOfLimits = 6, kMoveFirst = 7, kMoveLast = 9, kLastCommand = 11, kWriterGone = 12;
  std::vector<msg::JointState> ejs;
  std::vector<msg::CartesianPose> ecp;
  std::vector<msg::GroundTruth> truth;
  double target[7] = {0, 0, 0, 0, 0, 0, 0};
  for (int n = 0; n <= kTicks; ++n) {
    msg::JointState js, e;
    msg::CartesianPose c;
    msg::GroundTruth t;
    auto at = [&](const auto& m) { return m.header().tick() >= static_cast<uint64_t>(n); };
    ASSERT_TRUE(rig.js.PopUntil(js, at, 20000ms)) << n;
    ASSERT_TRUE(ecm_js.PopUntil(e, at, 20000ms)) << n;
    ASSERT_TRUE(ecm_cp.PopUntil(c, at, 20000ms)) << n;
    ASSERT_TRUE(rig.truth.PopUntil(t, at, 20000ms)) << n;
    ASSERT_EQ(e.header().tick(), static_cast<uint64_t>(n));
    ASSERT_EQ(c.header().tick(), static_cast<uint64_t>(n));
    ASSERT_EQ(t.header().tick(), static_cast<uint64_t>(n));
    ejs.push_back(e);
    ecp.push_back(c);
    truth.push_back(t);
    for (int i = 0; i < 2000 && rig.ImageCount() <= static_cast<size_t>(n); ++i) std::this_thread::sleep_for(1ms);
    if (n == kTicks) break;
    if (n < kWriterGone) {
      msg::JointCommand ec;
      hfv::dds::Stamp(ec, static_cast<uint64_t>(n), 0, "");
      if (n == 0) std::copy(e.position().begin(), e.position().end(), target);
      if (n >= kMoveFirst && n <= kMoveLast) target[0] = e.position()[0] + 1.4 * kYawCap * kTick;
      for (int i = 0; i < 7; ++i) ec.position()[i] = target[i];
      if (n == kNan) ec.position()[0] = std::nan("");
      if (n == kOutOfLimits) ec.position()[2] = 0.3;
      ec.hold(false);
      ecm_command->Write(ec);
    } else if (n == kWriterGone) {
      ecm_command.reset();
    }
    double q[7] = {0, 0, 0.1163, 0, 0, 0, 0};
    rig.SendCommand(static_cast<uint64_t>(n), q);
    rig.heartbeat.Publish(static_cast<uint64_t>(n), 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
  }
  ASSERT_EQ(sim.Wait(10000ms), 0);
  const std::string err = ReadFile(log);

  // Held joints until the first move: exactly ecm.joint_positions, the refused commands included.
  for (int n = 0; n <= kMoveFirst; ++n) {
    for (int i = 0; i < 4; ++i) EXPECT_EQ(ejs[n].position()[i], scene.q_ecm[i]) << "tick " << n << " joint " << i;
  }
  // At the cap: one cap x tick of yaw a tick, in sim time (33 steps of 1 rad/s x 1 ms).
  double worst_step_error = 0.0;
  for (int n = kMoveFirst + 1; n <= kMoveLast + 1; ++n) {
    const double step = ejs[n].position()[0] - ejs[n - 1].position()[0];
    worst_step_error = std::max(worst_step_error, std::abs(step - kYawCap * kTick));
    EXPECT_NEAR(step, kYawCap * kTick, 1e-12) << "tick " << n;
    EXPECT_NEAR(ejs[n].velocity()[0], kYawCap, 1e-9) << "tick " << n;
    for (int i = 1; i < 4; ++i) EXPECT_EQ(ejs[n].position()[i], scene.q_ecm[i]);
  }
  // Then it lands on the last target (0.4 cap x tick further) and stays: the watchdog holds it there.
  const double last_target = ejs[kMoveLast].position()[0] + 1.4 * kYawCap * kTick;
  for (int n = kLastCommand + 1; n <= kTicks; ++n) {
    EXPECT_EQ(ejs[n].position()[0], last_target) << "tick " << n;
    EXPECT_EQ(ejs[n].velocity()[0], 0.0) << "tick " << n;
  }
  const double yaw_moved = ejs[kTicks].position()[0] - scene.q_ecm[0];
  std::printf("[ecm] yaw per tick at the cap: %.15f rad (cap x tick %.15f, worst error %.3g), moved %.4f rad in "
              "total\n",
              ejs[kMoveFirst + 1].position()[0] - ejs[kMoveFirst].position()[0], kYawCap * kTick, worst_step_error,
              yaw_moved);

  // ECM/measured_cp is X_EC = FK of ECM/measured_js; the truth's landmark centres in C follow it (the PSM holds,
  // so the landmarks are fixed in W and p_C(n) = X_EC(n)^-1 X_EC(0) p_C(0)).
  hfv::kinematics::ChainData data(scene.ecm);
  double worst_fk = 0.0, worst_truth = 0.0;
  for (int n = 0; n <= kTicks; ++n) {
    Eigen::VectorXd q(4);
    for (int i = 0; i < 4; ++i) q[i] = ejs[n].position()[i];
    ASSERT_EQ(hfv::kinematics::ForwardKinematics(scene.ecm, q, data), hfv::kinematics::KinematicsStatus::kOk);
    const hfv::frames::Pose X_EC = PoseOf(ecp[n]);
    EXPECT_STREQ(ecp[n].header().frame_id().data(), "E");
    worst_fk = std::max(worst_fk, (X_EC.matrix() - data.X_BT.matrix()).cwiseAbs().maxCoeff());
    const hfv::frames::Pose X_CnC0 = X_EC.inverse() * PoseOf(ecp[0]);
    for (int k = 0; k < 4; ++k) {
      const hfv::frames::Vec3 p0(truth[0].ee_landmarks_C_m()[3 * k], truth[0].ee_landmarks_C_m()[3 * k + 1],
                                 truth[0].ee_landmarks_C_m()[3 * k + 2]);
      const hfv::frames::Vec3 pn(truth[n].ee_landmarks_C_m()[3 * k], truth[n].ee_landmarks_C_m()[3 * k + 1],
                                 truth[n].ee_landmarks_C_m()[3 * k + 2]);
      worst_truth = std::max(worst_truth, (X_CnC0 * p0 - pn).norm());
    }
  }
  std::printf("[ecm] |measured_cp - FK(measured_js)| <= %.3g, truth's landmarks in C vs the measured camera motion "
              "<= %.3g m\n",
              worst_fk, worst_truth);
  EXPECT_LT(worst_fk, 1e-6);     // the wire's quaternion: about 1e-16 rad, plus its normalisation
  EXPECT_LT(worst_truth, 1e-9);  // m

  // The rendered end-effector blobs shift as the truth's analytic image of them does.
  std::vector<std::array<double, 3>> blue;
  {
    std::lock_guard<std::mutex> lock(rig.image_mutex);
    ASSERT_EQ(rig.image_ticks.size(), static_cast<size_t>(kTicks + 1));
    blue = rig.image_blue;
  }
  auto truth_mean = [&](int n, int axis) {
    double s = 0.0;
    for (int k = 0; k < 4; ++k) s += truth[n].ee_landmarks_image_px()[2 * k + axis];
    return s / 4.0;
  };
  const int a = kMoveFirst, b = kTicks;
  const double du = blue[b][0] - blue[a][0], dv = blue[b][1] - blue[a][1];
  const double tdu = truth_mean(b, 0) - truth_mean(a, 0), tdv = truth_mean(b, 1) - truth_mean(a, 1);
  std::printf("[ecm] end-effector blobs (%.0f / %.0f px) moved (%.2f, %.2f) px in the image for %.4f rad of yaw; "
              "the truth's analytic centres (%.2f, %.2f) px\n",
              blue[a][2], blue[b][2], du, dv, yaw_moved, tdu, tdv);
  EXPECT_GT(blue[a][2], 20.0);
  EXPECT_GT(blue[b][2], 20.0);
  EXPECT_GT(std::hypot(tdu, tdv), 10.0);
  // The blue pixels' centroid weighs each blob by its thresholded area, the truth's mean does not: within 2 %
  // of the shift (+ 0.5 px), in the same direction.
  const double tolerance = 0.02 * std::hypot(tdu, tdv) + 0.5;
  EXPECT_NEAR(du, tdu, tolerance);
  EXPECT_NEAR(dv, tdv, tolerance);
  EXPECT_GT(du * tdu + dv * tdv, 0.0);

  // The refused commands, the watchdog's one hold, the stale and timeout counts: in the sim's exit line.
  EXPECT_NE(err.find("ECM/servo_jp refused: rejected: not finite"), std::string::npos) << err;
  EXPECT_NE(err.find("ECM/servo_jp refused: rejected: out of limits"), std::string::npos) << err;
  const size_t line = err.find("hfv-sim: ECM commands:");
  ASSERT_NE(line, std::string::npos) << err;
  const std::string counts = err.substr(line, err.find('\n', line) - line);
  std::printf("[ecm] %s\n", counts.c_str());
  // 10 usable commands (ticks 0-4, 7-11); tick 0's may come after the sim's reader matched it (then stale).
  EXPECT_TRUE(counts.find("accepted 10, ") != std::string::npos ||
              (counts.find("accepted 9, ") != std::string::npos && counts.find("stale 1,") != std::string::npos))
      << counts;
  EXPECT_NE(counts.find("rejected non-finite 1, out of limits 1, step 0, wrong size 0,"), std::string::npos) << counts;
  EXPECT_NE(counts.find("foreign 0; lockstep timeouts 0, holds 1"), std::string::npos) << counts;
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
