// hfv-ecm in the loop it serves, as real processes over real DDS in lockstep: hfv-sim, hfv-camera, hfv-force and
// hfv-ecm, with the test playing the PSM's commander (it holds the home pose, then presses the tool into the skin).
// The scene (configs/default.pbtxt with ecm_view enabled, one spot under the tool) starts with the endoscope
// yawed off the work, so that the tool's landmarks sit near the image's edge. From ground truth and the measured
// topics (never from what hfv-ecm says about itself) it checks that
// - hfv-ecm's command of tick n carries tick n, and the sim applies it (ECM/measured_js of tick n + 1);
// - the ECM brings the true landmark images into the central region (ecm_view.region_*, within deadband_px)
//   within a bound of ticks, and keeps them there while the tool is out of contact;
// - no joint ever moves by more than its cap (ecm_view.velocity_max) x one tick;
// - while the tool is in contact (PSM1/body/measured_cf.in_contact) with every landmark clear of the border
//   margin, the ECM does not move at all;
// and that `hfv-ecm --help` lists its ports, that hfv-ecm exits 1 saying why with ecm_view off or a bad ecm_view
// value (naming the field), and that a bad ecm_view value fails the config even with the view off.
// Usage: ecm_process_test --domain N --bin BUILD/services (ctest passes both).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "config/system_config.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

int g_domain = 210;
std::string g_bin;

std::string TmpPath(const std::string& name) { return "/tmp/hfv_ecm_test_" + std::to_string(getpid()) + "_" + name; }

/// configs/default.pbtxt with `from` replaced by `to` (each must occur once at least), written to a temporary file.
std::string ConfigWith(const std::vector<std::pair<std::string, std::string>>& edits, const std::string& name) {
  std::string text = ReadFile("configs/default.pbtxt");
  for (const auto& [from, to] : edits) {
    const size_t at = text.find(from);
    if (at == std::string::npos) throw std::runtime_error("config edit: '" + from + "' not found");
    text.replace(at, from.size(), to);
  }
  const std::string path = TmpPath(name + ".pbtxt");
  std::ofstream(path) << text;
  return path;
}

/// The scene of the test: the view law on, one spot (the middle one, under the tool at home), the ECM yawed by
/// 0.2 rad off its default pose (the tool's landmarks then start ~40 px from the image's left edge), and yaw and
/// pitch capped at 0.1 rad/s, below the wanted rate of that error, so that the caps bind.
std::string EcmScene() {
  return ConfigWith({{"enabled: false", "enabled: true"},
                     {"count: 5", "count: 1"},
                     {"joint_positions: [0, -0.32, 0.04, 0]", "joint_positions: [0.2, -0.32, 0.04, 0]"},
                     {"velocity_max: [0.4, 0.4, 0.05, 0.4]", "velocity_max: [0.1, 0.1, 0.05, 0.4]"}},
                    "scene");
}

std::string Service(const std::string& name) { return g_bin + "/" + name + "/hfv-" + name; }

std::vector<std::string> ServiceArgs(const std::string& name, const std::string& config) {
  return {Service(name), "--config", config, "--domain", std::to_string(g_domain), "--clock", "lockstep"};
}

/// The test's side of the wire: the PSM's commander (heartbeat "test-ik") and the observer of what it asserts on.
struct Rig {
  Rig()
      : participant(Options()),
        heartbeat(participant, "test-ik"),
        command(participant, topics::kServoJp),
        js(participant, topics::kMeasuredJs, 1 << 12),
        ecm_js(participant, topics::kEcmMeasuredJs, 1 << 12),
        ecm_cmd(participant, topics::kEcmServoJp, 1 << 12),
        truth(participant, topics::kGroundTruth, 1 << 12),
        wrench(participant, topics::kMeasuredCf, 1 << 12),
        colours(participant, topics::kLandmarkColours) {}

  static hfv::dds::ParticipantOptions Options() {
    hfv::dds::ParticipantOptions o;
    o.domain_id = g_domain;
    o.clock_mode = "lockstep";
    o.name = "ecm_process_test";
    return o;
  }

  /// Heartbeats STARTING until the sim's endpoints matched ours, then ACTIVE until its first state arrives.
  bool AnnounceReady() {
    auto matched = [&] { return command.counters().matched >= 1 && js.counters().matched >= 1; };
    for (int i = 0; i < 2400 && !matched(); ++i) {
      heartbeat.Publish(0, 0, msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
      std::this_thread::sleep_for(25ms);
    }
    for (int i = 0; i < 1200 && js.Queued() == 0; ++i) {
      heartbeat.Publish(0, 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
      std::this_thread::sleep_for(50ms);
    }
    return js.Queued() > 0;
  }

  void SendCommand(uint64_t tick, double insertion_m) {
    msg::JointCommand c;
    hfv::dds::Stamp(c, tick, 0, "");
    for (int i = 0; i < 7; ++i) c.position()[i] = 0.0;
    c.position()[2] = insertion_m;
    c.hold(false);
    command.Write(c);
    // The supervisor's part: the one spot is the target, so the camera reports its quartet and the view law centres
    // the tool together with it (with no target it only keeps the tool in view).
    msg::LandmarkColours lc;
    hfv::dds::Stamp(lc, tick, 0, "");
    lc.spot_count(1);
    lc.spots()[0] = msg::SPOT_TARGET;
    colours.Write(lc);
    heartbeat.Publish(tick, 0, msg::SERVICE_ACTIVE, 0, 0, 0, 0, 0);
  }

  hfv::dds::Participant participant;
  hfv::service::HeartbeatPublisher heartbeat;
  hfv::dds::Writer<msg::JointCommandPubSubType> command;
  hfv::dds::Reader<msg::JointStatePubSubType> js;
  hfv::dds::Reader<msg::JointStatePubSubType> ecm_js;
  hfv::dds::Reader<msg::JointCommandPubSubType> ecm_cmd;
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth;
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> wrench;
  hfv::dds::Writer<msg::LandmarkColoursPubSubType> colours;
};

/// The PSM's insertion at tick n: home (0.1163 m) until kPressFrom, then 0.5 mm a tick down to 2 mm below the
/// middle spot's touchdown (0.1463 m, default.pbtxt), then held.
constexpr int kPressFrom = 150;
double Insertion(int n) {
  const double home = 0.1163, press = 0.1463 + 0.002;
  return n < kPressFrom ? home : std::min(press, home + 0.0005 * (n - kPressFrom));
}

struct Tick {
  msg::JointState ecm_js;
  msg::GroundTruth truth;
  msg::FilteredWrench wrench;
};

/// The four true landmark images of a tick in absolute pixels: their box (u0, u1, v0, v1) and least distance to
/// the image edge.
struct Box {
  double u0 = 1e9, u1 = -1e9, v0 = 1e9, v1 = -1e9, border = 1e9;
};
Box TrueBox(const msg::GroundTruth& t, const hfv::camera::Intrinsics& k) {
  Box b;
  for (int i = 0; i < 4; ++i) {
    const double u = t.ee_landmarks_image_px()[2 * i] + k.cx_px, v = t.ee_landmarks_image_px()[2 * i + 1] + k.cy_px;
    b.u0 = std::min(b.u0, u);
    b.u1 = std::max(b.u1, u);
    b.v0 = std::min(b.v0, v);
    b.v1 = std::max(b.v1, v);
    b.border = std::min({b.border, u + 0.5, k.width_px - 0.5 - u, v + 0.5, k.height_px - 0.5 - v});
  }
  return b;
}

/// How far the box sticks out of the region (fractions of the image) [px]; 0 inside.
double OutOfRegion(const Box& b, const hfv::ecm::EcmViewLawParams& p, const hfv::camera::Intrinsics& k) {
  const double W = k.width_px, H = k.height_px;
  return std::max({0.0, p.region_u_min * W - b.u0, b.u1 - p.region_u_max * W, p.region_v_min * H - b.v0,
                   b.v1 - p.region_v_max * H});
}

TEST(EcmProcess, LockstepBringsTheToolIntoTheRegionWithinItsCapsAndHoldsInContact) {
  const std::string config = EcmScene();
  const hfv::model::Scene scene = hfv::model::LoadScene(config);
  ASSERT_TRUE(scene.ecm_moves);
  const hfv::ecm::EcmViewLawParams& law = scene.ecm_view;
  const int kTicks = 280;
  Rig rig;
  const std::string logs[] = {TmpPath("force.log"), TmpPath("camera.log"), TmpPath("ecm.log"), TmpPath("sim.log")};
  for (const auto& l : logs) std::remove(l.c_str());
  ChildProcess force(ServiceArgs("force", config), logs[0]);
  ChildProcess camera(ServiceArgs("camera", config), logs[1]);
  ChildProcess ecm(ServiceArgs("ecm", config), logs[2]);
  std::vector<std::string> sim_args = ServiceArgs("sim", config);
  sim_args.insert(sim_args.end(), {"--await", "test-ik,camera,force,ecm", "--max-ticks", std::to_string(kTicks)});
  ChildProcess sim(sim_args, logs[3]);
  ASSERT_TRUE(rig.AnnounceReady()) << ReadFile(logs[3]) << ReadFile(logs[2]);

  std::vector<Tick> ticks;
  for (int n = 0; n <= kTicks; ++n) {
    Tick t;
    msg::JointState js;
    auto at = [&](const auto& m) { return m.header().tick() >= static_cast<uint64_t>(n); };
    ASSERT_TRUE(rig.js.PopUntil(js, at, 20000ms)) << "tick " << n << "\n" << ReadFile(logs[2]);
    ASSERT_TRUE(rig.ecm_js.PopUntil(t.ecm_js, at, 20000ms)) << n;
    ASSERT_TRUE(rig.truth.PopUntil(t.truth, at, 20000ms)) << n;
    ASSERT_TRUE(rig.wrench.PopUntil(t.wrench, at, 20000ms)) << n;
    ASSERT_EQ(t.ecm_js.header().tick(), static_cast<uint64_t>(n)) << "a tick was skipped";
    ASSERT_EQ(t.truth.header().tick(), static_cast<uint64_t>(n));
    ASSERT_EQ(t.wrench.header().tick(), static_cast<uint64_t>(n));
    ticks.push_back(t);
    if (n < kTicks) rig.SendCommand(static_cast<uint64_t>(n), Insertion(n));
  }
  EXPECT_EQ(sim.Wait(20000ms), 0) << ReadFile(logs[3]);
  std::this_thread::sleep_for(300ms);
  std::vector<msg::JointCommand> commands;
  for (msg::JointCommand c; rig.ecm_cmd.Pop(c);) commands.push_back(c);
  EXPECT_EQ(ecm.Kill(), 0) << ReadFile(logs[2]);
  const std::string ecm_log = ReadFile(logs[2]);

  // One command per tick, of that tick, applied by the sim: ECM/measured_js of tick n + 1 is command n.
  ASSERT_GE(commands.size(), static_cast<size_t>(kTicks)) << ecm_log;
  for (int n = 0; n < kTicks; ++n) {
    ASSERT_EQ(commands[n].header().tick(), static_cast<uint64_t>(n)) << ecm_log;
    ASSERT_FALSE(commands[n].hold()) << n;
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(ticks[n + 1].ecm_js.position()[i], commands[n].position()[i], 1e-12) << "tick " << n << " joint " << i;
    }
  }
  // Within the caps, every tick, every joint; and at a cap for some ticks (else the check proves little).
  double worst_ratio = 0.0;
  for (int n = 0; n < kTicks; ++n) {
    for (int i = 0; i < 4; ++i) {
      const double step = std::abs(ticks[n + 1].ecm_js.position()[i] - ticks[n].ecm_js.position()[i]);
      const double cap = law.velocity_max[i] * scene.tick_s;
      worst_ratio = std::max(worst_ratio, step / cap);
      EXPECT_LE(step, cap * (1.0 + 1e-9)) << "tick " << n << " joint " << i;
    }
  }
  EXPECT_GT(worst_ratio, 0.99) << "no joint reached its cap";
  // Off the work at the start (the scene is what the test claims), in the region within the bound, and kept there
  // while out of contact.
  const Box start = TrueBox(ticks[0].truth, scene.intrinsics);
  const double start_out = OutOfRegion(start, law, scene.intrinsics);
  EXPECT_GT(start_out, 60.0) << "the tool's landmarks start inside the region: the test proves nothing";
  int entered = -1;
  for (int n = 0; n < kPressFrom; ++n) {
    if (entered < 0 && OutOfRegion(TrueBox(ticks[n].truth, scene.intrinsics), law, scene.intrinsics) <= law.deadband_px) {
      entered = n;
    }
  }
  const int kBound = 90;  // ticks (3 s): the error's time constant is 1 / image_gain_per_s = 0.67 s
  ASSERT_GE(entered, 0) << "never entered the region";
  EXPECT_LE(entered, kBound);
  for (int n = entered; n < kPressFrom; ++n) {
    EXPECT_LE(OutOfRegion(TrueBox(ticks[n].truth, scene.intrinsics), law, scene.intrinsics), law.deadband_px) << n;
  }
  // In contact, landmarks clear of the border margin: the ECM stands still.
  int contact_ticks = 0;
  for (int n = kPressFrom; n < kTicks; ++n) {
    if (!ticks[n].wrench.in_contact() || !ticks[n].wrench.healthy()) continue;
    if (TrueBox(ticks[n].truth, scene.intrinsics).border <= law.border_margin_px + 2.0) continue;
    contact_ticks++;
    for (int i = 0; i < 4; ++i) {
      EXPECT_EQ(ticks[n + 1].ecm_js.position()[i], ticks[n].ecm_js.position()[i]) << "tick " << n << " joint " << i;
    }
  }
  EXPECT_GE(contact_ticks, 30) << "too few ticks in contact to show the hold";
  const Box end = TrueBox(ticks[kPressFrom - 1].truth, scene.intrinsics);
  std::printf("[ecm] start box u [%.1f, %.1f] v [%.1f, %.1f] px (%.1f px out of the region); in the region at tick "
              "%d; box before the press u [%.1f, %.1f] v [%.1f, %.1f]; yaw %.4f -> %.4f rad, pitch %.4f -> %.4f rad; "
              "worst step / cap %.3f; %d ticks in contact held\n",
              start.u0, start.u1, start.v0, start.v1, start_out, entered, end.u0, end.u1, end.v0, end.v1,
              ticks[0].ecm_js.position()[0], ticks[kPressFrom].ecm_js.position()[0], ticks[0].ecm_js.position()[1],
              ticks[kPressFrom].ecm_js.position()[1], worst_ratio, contact_ticks);
  for (auto* p : {&force, &camera}) EXPECT_EQ(p->Kill(), 0);
}

/// The count after `key` in the sim's exit line "hfv-sim: ECM commands: ..." (-1 if absent).
long SimEcmCount(const std::string& log, const std::string& key) {
  return hfv::testing::CountInLine(log, "hfv-sim: ECM commands:", key);
}

/// The tick of hfv-ecm's line "hfv-ecm: tick N: joined a running loop" (-1 if absent).
long JoinedTick(const std::string& log) {
  const std::string tail = ": joined a running loop";
  const size_t at = log.find(tail);
  const std::string head = "hfv-ecm: tick ";
  const size_t from = at == std::string::npos ? std::string::npos : log.rfind(head, at);
  if (from == std::string::npos) return -1;
  return std::stol(log.substr(from + head.size(), at - from - head.size()));
}

// kill -9 of hfv-ecm while it tracks: the sim stops waiting for it, its ECM watchdog holds the ECM (no joint moves
// from the watchdog's bound of sim time on), and a restarted hfv-ecm re-enters through its hold and moves again.
TEST(EcmProcess, KillNineHoldsTheEcmAtTheSimsWatchdogAndARestartMovesItAgain) {
  const std::string config = ConfigWith({{"enabled: false", "enabled: true"},
                                         {"count: 5", "count: 1"},
                                         {"joint_positions: [0, -0.32, 0.04, 0]", "joint_positions: [0.2, -0.32, 0.04, 0]"},
                                         {"velocity_max: [0.4, 0.4, 0.05, 0.4]", "velocity_max: [0.1, 0.1, 0.05, 0.4]"},
                                         {"lockstep_wall_timeout_s: 10", "lockstep_wall_timeout_s: 5"}},
                                        "fault");
  const hfv::model::Scene scene = hfv::model::LoadScene(config);
  const int kTicks = 320, kKill = 20, kRestart = 60;
  Rig rig;
  const std::string logs[] = {TmpPath("f_force.log"), TmpPath("f_camera.log"), TmpPath("f_ecm.log"),
                              TmpPath("f_sim.log"), TmpPath("f_ecm2.log")};
  for (const auto& l : logs) std::remove(l.c_str());
  ChildProcess force(ServiceArgs("force", config), logs[0]);
  ChildProcess camera(ServiceArgs("camera", config), logs[1]);
  ChildProcess ecm(ServiceArgs("ecm", config), logs[2]);
  std::vector<std::string> sim_args = ServiceArgs("sim", config);
  sim_args.insert(sim_args.end(), {"--await", "test-ik,camera,force,ecm", "--max-ticks", std::to_string(kTicks)});
  ChildProcess sim(sim_args, logs[3]);
  ASSERT_TRUE(rig.AnnounceReady()) << ReadFile(logs[3]);
  std::vector<msg::JointState> ejs;
  for (int n = 0; n <= kTicks; ++n) {
    msg::JointState js, e;
    auto at = [&](const auto& m) { return m.header().tick() >= static_cast<uint64_t>(n); };
    ASSERT_TRUE(rig.js.PopUntil(js, at, 30000ms)) << "tick " << n << "\n" << ReadFile(logs[3]);
    ASSERT_TRUE(rig.ecm_js.PopUntil(e, at, 30000ms)) << n;
    ASSERT_EQ(e.header().tick(), static_cast<uint64_t>(n));
    ejs.push_back(e);
    if (n == kKill) ecm.Signal(SIGKILL);
    if (n == kRestart) ecm.Start(ServiceArgs("ecm", config), logs[4]);
    // After the restart the loop goes at most 20 ticks a second of wall time (the sim waits for this commander),
    // so that the new process's discovery (5-6 s here) happens within the run, however fast the machine.
    if (n >= kRestart) std::this_thread::sleep_for(50ms);
    if (n < kTicks) rig.SendCommand(static_cast<uint64_t>(n), Insertion(0));
  }
  EXPECT_EQ(sim.Wait(20000ms), 0);
  std::this_thread::sleep_for(300ms);
  std::vector<uint64_t> command_ticks;
  for (msg::JointCommand c; rig.ecm_cmd.Pop(c);) command_ticks.push_back(c.header().tick());
  EXPECT_EQ(ecm.Kill(), 0) << ReadFile(logs[4]);
  const std::string sim_log = ReadFile(logs[3]), ecm2_log = ReadFile(logs[4]);

  // The commands: the first hfv-ecm's up to the kill, then the second's from some tick after kRestart.
  uint64_t last_before = 0, first_after = 0;
  for (uint64_t t : command_ticks) {
    if (t <= static_cast<uint64_t>(kKill) + 1) last_before = std::max(last_before, t);
    if (t >= static_cast<uint64_t>(kRestart) && first_after == 0) first_after = t;
  }
  ASSERT_GE(last_before, static_cast<uint64_t>(kKill - 1));
  ASSERT_GT(first_after, 0u) << "the restarted hfv-ecm sent nothing:\n" << ecm2_log;
  // Held from the watchdog's bound of sim time after the last command on, until the restarted hfv-ecm's hold ends
  // (it joins a running loop: 0.5 s of held joints first). Its first command is the tick it says it joined at: the
  // sim may match its writer some ticks before this test's reader does, so first_after can be later.
  const double watchdog_s = hfv::config::LoadSystemConfig(config).sim().watchdog_s();
  const int held_from = static_cast<int>(last_before) + 1 + static_cast<int>(std::ceil(watchdog_s / scene.tick_s));
  const int rejoin_ticks = static_cast<int>(std::ceil(0.5 / scene.tick_s));
  const long joined = JoinedTick(ecm2_log);
  ASSERT_GE(joined, kRestart) << "the restarted hfv-ecm did not say when it joined:\n" << ecm2_log;
  ASSERT_LE(joined, static_cast<long>(first_after));
  const int held_to = static_cast<int>(joined) + rejoin_ticks;  // ECM/measured_js after its last held command
  ASSERT_LT(held_to, kTicks);
  for (int n = held_from; n <= held_to; ++n) {
    for (int i = 0; i < 4; ++i) {
      EXPECT_EQ(ejs[n].position()[i], ejs[held_from].position()[i]) << "tick " << n << " joint " << i;
    }
  }
  EXPECT_GE(SimEcmCount(sim_log, "holds"), 1) << sim_log;
  // It moves again (toward the region: the yaw keeps decreasing from where it was held).
  const double held_yaw = ejs[held_from].position()[0], end_yaw = ejs[kTicks].position()[0];
  EXPECT_LT(end_yaw, held_yaw - 0.01) << "the restarted hfv-ecm did not move the ECM:\n" << ecm2_log;
  EXPECT_LT(held_yaw, ejs[0].position()[0]) << "the first hfv-ecm had not moved before the kill";
  std::printf("[ecm fault] last command of the first hfv-ecm: tick %llu; held from tick %d (watchdog %.3f s) to %d; "
              "the second joined at tick %ld (its first command seen here: tick %llu); yaw %.4f -> held %.4f -> "
              "%.4f rad; sim ECM holds %ld\n",
              static_cast<unsigned long long>(last_before), held_from, watchdog_s, held_to, joined,
              static_cast<unsigned long long>(first_after), ejs[0].position()[0], held_yaw, end_yaw,
              SimEcmCount(sim_log, "holds"));
  for (auto* p : {&force, &camera}) EXPECT_EQ(p->Kill(), 0);
}

TEST(EcmProcess, HelpListsThePortsAndABadConfigExitsOneNamingTheField) {
  const std::string log = TmpPath("cli.log");
  std::remove(log.c_str());
  ChildProcess help({Service("ecm"), "--help"}, log);
  ASSERT_EQ(help.Wait(10000ms), 0);
  const std::string text = ReadFile(log);
  for (const char* port : {"ECM/measured_js", "hfv/features", "hfv/spot_targets", "PSM1/body/measured_cf",
                           "ECM/servo_jp"}) {
    EXPECT_NE(text.find(port), std::string::npos) << port << " not in --help:\n" << text;
  }
  struct Case {
    std::string config, expect;
  };
  const Case cases[] = {
      {"configs/default.pbtxt", "ecm_view.enabled is not true"},
      {ConfigWith({{"enabled: false", "enabled: true"}, {"velocity_max: [0.4, 0.4, 0.05, 0.4]",
                                                        "velocity_max: [0.4, 0.4, 0.25, 0.4]"}},
                  "fast"),
       "ecm_view.velocity_max[2]"},
  };
  for (const Case& c : cases) {
    std::remove(log.c_str());
    ChildProcess p(ServiceArgs("ecm", c.config), log);
    EXPECT_EQ(p.Wait(20000ms), 1) << c.config;
    const std::string err = ReadFile(log);
    EXPECT_NE(err.find(c.expect), std::string::npos) << c.config << ":\n" << err;
  }
  // A bad ecm_view value fails the config even with the view off (every service builds the Scene that checks it).
  std::remove(log.c_str());
  const std::string off = ConfigWith({{"region_u_min: 0.25", "region_u_min: 0.8"}}, "region");
  ChildProcess check({g_bin + "/config_tool/hfv-config", "check", off}, log);
  EXPECT_EQ(check.Wait(20000ms), 1);
  EXPECT_NE(ReadFile(log).find("ecm_view.region_u_max"), std::string::npos) << ReadFile(log);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}},
                                   "ecm_process_test --domain N --bin BUILD/services")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
