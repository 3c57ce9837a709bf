// The closed loop end to end (MISSION §9, §10; issue 5): the six services as separate binaries over real DDS,
// in lockstep, inside the test's network namespace, with image features and PnP depth. The test itself is the
// recorder: it subscribes to the ground truth, the task state, the controller's and the IK's status and the
// features, keeps every tick, and recomputes the MISSION §9 figures from that recording with common/metrics
// (not from any service's summary). It fails if a feature came from the oracle or a depth from ground truth.
//
// Scenarios: the default scene (5 spots) twice (the two recordings must be identical), 200 and 2000 N/m, and
// the depth-uncertainty contrast: with the marker height 2 mm off either way, the hybrid law still meets the
// bar while the vision-only baseline (C = 0) ends without contact or pressing about k x 2 mm.
// Usage: e2e_test --domain N --bin DIR (the build's services/ directory).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "child_process.hpp"
#include "config/system_config.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "metrics/run_metrics.hpp"
#include "model/model.hpp"
#include "service/heartbeat.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

int g_domain = 80;
std::string g_bin;

struct Recording {
  std::map<uint64_t, msg::GroundTruth> truth;
  std::map<uint64_t, msg::ControlStatus> control;
  std::map<uint64_t, msg::IkStatus> ik;
  std::map<uint64_t, msg::TaskState> task;
  uint64_t features = 0, features_from_oracle = 0, features_not_pnp = 0, features_valid = 0;
  uint64_t force_limited = 0;  ///< commands the sim's force guard cut back (the last hfv/sim_status's count)
  uint64_t sim_statuses = 0;
  bool done = false;
  uint64_t done_tick = 0;
  std::string log_dir;
  double wall_s = 0.0;  ///< from the first recorded tick to the end of the run
};

/// Runs one scenario: `overlay` (text format, may be empty) over configs/default.pbtxt; returns what was recorded
/// up to the tick the task reached DONE (or FAULT) or `max_sim_s` passed.
Recording RunScenario(const std::string& name, const std::string& overlay, double max_sim_s) {
  Recording rec;
  const std::string dir = hfv::testing::FreshDir("/tmp/hfv_e2e_" + std::to_string(getpid()) + "_" + name);
  rec.log_dir = dir;
  const std::string overlay_path = dir + "/overlay.pbtxt", config = dir + "/config.pbtxt";
  std::ofstream(overlay_path) << overlay;
  {
    ChildProcess merge({g_bin + "/config_tool/hfv-config", "merge", "--base", "configs/default.pbtxt", "--overlay",
                        overlay_path, "--out", config},
                       dir + "/merge.log");
    EXPECT_EQ(merge.Wait(20000ms), 0) << ReadFile(dir + "/merge.log");
  }
  const hfv::config::System system = hfv::config::LoadSystemConfig(config);

  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.clock_mode = "lockstep";
  o.name = "e2e_test";
  hfv::dds::Participant p(o);
  hfv::service::HeartbeatPublisher heartbeat(p, "e2e");
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth(p, topics::kGroundTruth, p.Profile(QosClass::kStatus), 1 << 16);
  hfv::dds::Reader<msg::ControlStatusPubSubType> control(p, topics::kControlStatus, p.Profile(QosClass::kStatus),
                                                         1 << 16);
  hfv::dds::Reader<msg::IkStatusPubSubType> ik(p, topics::kIkStatus, p.Profile(QosClass::kStatus), 1 << 16);
  hfv::dds::Reader<msg::TaskStatePubSubType> task(p, topics::kTaskState, p.Profile(QosClass::kState), 1 << 12);
  hfv::dds::Reader<msg::FeaturesPubSubType> features(p, topics::kFeatures, p.Profile(QosClass::kSensor), 1 << 16);
  hfv::dds::Reader<msg::SimStatusPubSubType> sim_status(p, topics::kSimStatus, p.Profile(QosClass::kStatus), 1 << 16);

  auto args = [&](const std::string& service) {
    return std::vector<std::string>{g_bin + "/" + service + "/hfv-" + service, "--config", config, "--domain",
                                    std::to_string(g_domain), "--clock", "lockstep"};
  };
  std::vector<std::unique_ptr<ChildProcess>> procs;
  auto sim_args = args("sim");
  sim_args.insert(sim_args.end(), {"--await", "camera,force,controller,ik,supervisor,e2e"});
  procs.push_back(std::make_unique<ChildProcess>(sim_args, dir + "/sim.log"));
  for (const char* s : {"camera", "force", "controller", "ik"}) {
    procs.push_back(std::make_unique<ChildProcess>(args(s), dir + "/" + s + ".log"));
  }
  auto sup = args("supervisor");
  sup.insert(sup.end(), {"--journal", dir + "/journal"});
  procs.push_back(std::make_unique<ChildProcess>(sup, dir + "/supervisor.log"));

  const auto start = std::chrono::steady_clock::now();
  auto first_tick_wall = start;
  bool ready = false;
  double sim_s = 0.0;
  while (std::chrono::steady_clock::now() - start < 600s) {
    if (!ready) {
      ready = truth.counters().matched >= 1 && control.counters().matched >= 1 && ik.counters().matched >= 1 &&
              task.counters().matched >= 1 && features.counters().matched >= 1;
    }
    heartbeat.Publish(0, 0, ready ? msg::SERVICE_ACTIVE : msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
    msg::GroundTruth g;
    while (truth.Pop(g)) {
      rec.truth[g.header().tick()] = g;
      sim_s = g.header().stamp_ns() * 1e-9;
    }
    msg::ControlStatus c;
    while (control.Pop(c)) rec.control[c.header().tick()] = c;
    msg::IkStatus k;
    while (ik.Pop(k)) rec.ik[k.header().tick()] = k;
    msg::Features f;
    while (features.Pop(f)) {
      rec.features++;
      if (f.from_oracle()) rec.features_from_oracle++;
      if (f.depth_source() != msg::DEPTH_PNP) rec.features_not_pnp++;
      if (f.valid()) rec.features_valid++;
    }
    msg::SimStatus ss;
    while (sim_status.Pop(ss)) {
      rec.sim_statuses++;
      rec.force_limited = std::max<uint64_t>(rec.force_limited, ss.commands_force_limited());
    }
    msg::TaskState t;
    while (task.Pop(t)) {
      rec.task[t.header().tick()] = t;
      if (!rec.done && (t.phase() == msg::PHASE_DONE || t.phase() == msg::PHASE_FAULT)) {
        rec.done = true;
        rec.done_tick = t.header().tick();
      }
    }
    if (rec.truth.empty()) first_tick_wall = std::chrono::steady_clock::now();
    if (rec.done && !rec.truth.empty() && rec.truth.rbegin()->first >= rec.done_tick) break;
    if (sim_s > max_sim_s) break;
    bool crashed = false;
    for (auto& proc : procs) crashed = crashed || proc->Wait(0ms) >= 0;
    if (crashed) {
      ADD_FAILURE() << name << ": a service exited early (logs in " << dir << ")";
      break;
    }
    std::this_thread::sleep_for(20ms);
  }
  rec.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - first_tick_wall).count();
  for (auto& proc : procs) EXPECT_EQ(proc->Kill(), 0) << name << ": a service did not stop cleanly (logs in " << dir << ")";
  return rec;
}

std::vector<hfv::metrics::TickSample> Samples(const Recording& rec, const hfv::config::System& system) {
  std::vector<hfv::metrics::TickSample> out;
  const msg::TaskState* task = nullptr;
  auto it = rec.task.begin();
  for (const auto& [tick, gt] : rec.truth) {
    if (rec.done && tick > rec.done_tick) break;
    while (it != rec.task.end() && it->first <= tick) task = &(it++)->second;
    hfv::metrics::TickSample s;
    s.tick = tick;
    s.sim_time_s = gt.header().stamp_ns() * 1e-9;
    s.step_s = system.sim().physics_step_s();
    if (task != nullptr) {
      s.phase = task->phase();
      s.current_spot = task->current_spot();
      for (int i = 0; i < 8; ++i) s.spot_status[i] = task->spots()[i];
    }
    s.normal_force_n.assign(gt.normal_force_samples_n().begin(), gt.normal_force_samples_n().begin() + gt.sample_count());
    const auto X_WT = hfv::frames::FromPositionQuaternion(gt.X_WT_position_m().data(), gt.X_WT_orientation_xyzw().data());
    s.tip_W = X_WT.translation();
    s.tool_z_W = X_WT.linear().col(2);
    if (auto c = rec.control.find(tick); c != rec.control.end()) {
      s.servo_error_px = c->second.servo_error_px_rms();
      s.controller_holding = c->second.holding();
    }
    if (auto k = rec.ik.find(tick); k != rec.ik.end()) {
      s.ik_failure = k->second.holding() && (k->second.hold_reason() == msg::HOLD_UNREACHABLE ||
                                             k->second.hold_reason() == msg::HOLD_NOT_CONVERGED);
    }
    out.push_back(std::move(s));
  }
  return out;
}

hfv::report::RunSummary Judge(const std::string& name, const Recording& rec) {
  const hfv::config::System system = hfv::config::LoadSystemConfig(rec.log_dir + "/config.pbtxt");
  const hfv::model::Scene scene(system);
  hfv::metrics::RunInfo info;
  info.f_d_n = system.task().f_d_n();
  info.f_max_n = system.task().f_max_n();
  info.dwell_window_s = system.task().dwell_s();
  const uint32_t visit = system.task().spots_to_visit() == 0 ? scene.X_WS.size() : system.task().spots_to_visit();
  for (uint32_t i = 0; i < visit; ++i) info.spot_centres_W.push_back(scene.X_WS[i].translation());
  hfv::report::RunSummary r = hfv::metrics::ComputeSummary(info, Samples(rec, system));
  r.set_wall_time_s(rec.wall_s);
  r.set_real_time_factor(rec.wall_s > 0.0 ? r.sim_time_s() / rec.wall_s : 0.0);
  std::printf("[%s] %llu ticks, %llu features (%llu valid)\n%s", name.c_str(),
              static_cast<unsigned long long>(rec.truth.size()), static_cast<unsigned long long>(rec.features),
              static_cast<unsigned long long>(rec.features_valid), hfv::metrics::FormatTable(r).c_str());
  EXPECT_EQ(rec.features_from_oracle, 0u) << name << ": features came from the oracle";
  EXPECT_EQ(rec.features_not_pnp, 0u) << name << ": depths did not come from PnP";
  // The sim's force guard (sim.force_guard_n) never acts in these scenes: nothing comes near it.
  EXPECT_GT(rec.sim_statuses, 0u) << name;
  EXPECT_EQ(rec.force_limited, 0u) << name << ": the force guard cut back commands in a normal run";
  std::printf("[%s] force guard: %llu commands cut back\n", name.c_str(),
              static_cast<unsigned long long>(rec.force_limited));
  EXPECT_GT(rec.features, 0u);
  return r;
}

void ExpectBar(const std::string& name, const hfv::report::RunSummary& r) {
  EXPECT_EQ(r.spots_sutured(), r.spots_total()) << name;
  for (const auto& s : r.spots()) EXPECT_TRUE(s.meets_bar()) << name << " spot " << s.spot() << ": " << s.DebugString();
}

/// Mean true normal force over the last second of the first spot's servo and dwell (before it ended).
double EndOfServoForce(const Recording& rec) {
  const msg::TaskState* task = nullptr;
  auto it = rec.task.begin();
  std::vector<std::pair<uint64_t, std::vector<double>>> servo;  // ticks of spot 0's first servo
  bool left = false;
  for (const auto& [tick, gt] : rec.truth) {
    while (it != rec.task.end() && it->first <= tick) task = &(it++)->second;
    if (task == nullptr) continue;
    const bool in = task->current_spot() == 0 &&
                    (task->phase() == msg::PHASE_SERVO || task->phase() == msg::PHASE_CONTACT_DWELL);
    if (in && !left) {
      servo.push_back({tick, std::vector<double>(gt.normal_force_samples_n().begin(),
                                                 gt.normal_force_samples_n().begin() + gt.sample_count())});
    } else if (!servo.empty() && !in) {
      left = true;
    }
  }
  double sum = 0.0;
  size_t n = 0;
  for (size_t k = servo.size() > 30 ? servo.size() - 30 : 0; k < servo.size(); ++k) {
    for (double v : servo[k].second) {
      sum += v;
      ++n;
    }
  }
  return n > 0 ? sum / static_cast<double>(n) : 0.0;
}

TEST(EndToEnd, DefaultSceneMeetsTheBarAndTwoRunsRecordTheSame) {
  const Recording a = RunScenario("default_a", "", 300.0);
  ASSERT_TRUE(a.done) << "logs in " << a.log_dir;
  ExpectBar("default", Judge("default", a));
  const Recording b = RunScenario("default_b", "", 300.0);
  ASSERT_TRUE(b.done);
  EXPECT_EQ(a.done_tick, b.done_tick);
  size_t differing = 0;
  for (const auto& [tick, ga] : a.truth) {
    if (tick > a.done_tick) break;
    auto gb = b.truth.find(tick);
    if (gb == b.truth.end() ||
        std::memcmp(&ga.X_WT_position_m(), &gb->second.X_WT_position_m(), sizeof(double) * 3) != 0 ||
        std::memcmp(ga.normal_force_samples_n().data(), gb->second.normal_force_samples_n().data(),
                    sizeof(double) * 64) != 0) {
      differing++;
    }
  }
  EXPECT_EQ(differing, 0u) << "lockstep runs differ at " << differing << " ticks";
  std::printf("[determinism] %llu ticks compared, %zu differ\n", static_cast<unsigned long long>(a.done_tick + 1),
              differing);
}

TEST(EndToEnd, SoftAndStiffSkinMeetTheBar) {
  for (const auto& [name, k] : {std::pair<const char*, int>{"soft_200", 200}, {"stiff_2000", 2000}}) {
    const Recording r = RunScenario(name, "skin { stiffness_n_per_m: " + std::to_string(k) + " }\n", 300.0);
    ASSERT_TRUE(r.done) << name;
    ExpectBar(name, Judge(name, r));
  }
}

TEST(EndToEnd, MarkerHeightErrorHybridHoldsVisionOnlyMisses) {
  // One spot each; the vision-only runs end by the servo timeout (no dwell is ever judged good).
  const std::string one_spot = "task { spots_to_visit: 1 servo_timeout_s: 15 max_retries: 0 }\n";
  const double k = 500.0, f_d = 0.5;
  for (const auto& [name, told] : {std::pair<const char*, double>{"told_high", 0.008}, {"told_low", 0.004}}) {
    const std::string height = "landmarks { told_marker_height_m: " + std::to_string(told) + " }\n";
    const Recording hybrid = RunScenario(std::string("hybrid_") + name, one_spot + height, 120.0);
    ASSERT_TRUE(hybrid.done) << name;
    ExpectBar(std::string("hybrid ") + name, Judge(std::string("hybrid_") + name, hybrid));
    const Recording vision =
        RunScenario(std::string("vision_") + name, one_spot + height + "controller { force_mode: NONE }\n", 120.0);
    const hfv::report::RunSummary v = Judge(std::string("vision_") + name, vision);
    const double f_end = EndOfServoForce(vision);
    std::printf("[%s] vision only: true force at the end of servo %.4f N (k x 2 mm = %.3f N)\n", name, f_end,
                k * 0.002);
    EXPECT_FALSE(v.spots(0).meets_bar()) << name;
    if (told > 0.006) {
      EXPECT_LT(f_end, 0.1 * f_d) << name << ": vision only should stop short of contact";
    } else {
      EXPECT_NEAR(f_end, k * 0.002, 0.2 * k * 0.002) << name << ": vision only should press about k x 2 mm";
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}},
                                   "e2e_test --domain N --bin BUILD/services")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
