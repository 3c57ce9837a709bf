// The closed loop end to end: the six services and the judge (hfv-evaluate) as separate binaries over real
// DDS, in lockstep, inside the test's network namespace, with image features and PnP depth. The test is also a
// recorder: it subscribes to the ground truth, the task state, the controller's and the IK's status and the
// features and keeps every tick. From that recording it recomputes the bar with a second, small implementation
// written here (Recompute; it shares nothing with common/metrics but the config and the true scene) and compares
// every figure with the judge's summary.json. It fails if a feature came from the oracle or a depth from ground
// truth, or if the judge or this recording missed a tick.
//
// Every run is under DDS Security (the test PKI of --pki), but the default scene's second run, which has it off:
// the two recordings must be identical, every tick's ground truth to the bit, so security changes nothing
// in lockstep.
// Scenarios: the default scene (5 spots) twice (the two recordings must be identical), 200 and 2000 N/m, and
// the depth-uncertainty contrast: with the marker height 2 mm off either way, the hybrid law still meets the
// bar while the vision-only baseline (C = 0) ends without contact or pressing about k x 2 mm.
// Usage: e2e_test --domain N --bin DIR --pki DIR (the build's services/ directory; a deploy/pki folder).
#include <google/protobuf/util/json_util.h>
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
std::string g_bin, g_pki;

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
  double start_s = 0.0;  ///< wall time from starting the services to the first recorded tick (discovery)
  int judge_exit = -1;  ///< hfv-evaluate's exit code
  hfv::report::RunSummary summary;  ///< hfv-evaluate's summary.json
  bool summary_read = false;
};

/// Runs one scenario: `overlay` (text format, may be empty) over configs/default.pbtxt; returns what was recorded
/// up to the tick the task reached DONE (or FAULT) or `max_sim_s` passed. `secure`: every process, the test's
/// participant too (identity hfv-test), under DDS Security with the PKI of --pki; else all with it off.
Recording RunScenario(const std::string& name, const std::string& overlay, double max_sim_s, bool secure = true) {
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
  if (secure) {
    o.security_dir = g_pki;
    o.identity = "hfv-test";
  }
  hfv::dds::Participant p(o);
  hfv::service::HeartbeatPublisher heartbeat(p, "e2e");
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth(p, topics::kGroundTruth, 1 << 16);
  hfv::dds::Reader<msg::ControlStatusPubSubType> control(p, topics::kControlStatus,
                                                         1 << 16);
  hfv::dds::Reader<msg::IkStatusPubSubType> ik(p, topics::kIkStatus, 1 << 16);
  hfv::dds::Reader<msg::TaskStatePubSubType> task(p, topics::kTaskState, 1 << 12);
  hfv::dds::Reader<msg::FeaturesPubSubType> features(p, topics::kFeatures, 1 << 16);
  hfv::dds::Reader<msg::SimStatusPubSubType> sim_status(p, topics::kSimStatus, 1 << 16);

  auto args = [&](const std::string& service) {
    return std::vector<std::string>{g_bin + "/" + service + "/hfv-" + service, "--config", config, "--domain",
                                    std::to_string(g_domain), "--clock", "lockstep", "--security",
                                    secure ? g_pki : "off"};
  };
  std::vector<std::unique_ptr<ChildProcess>> procs;
  // A scene with the view law on runs hfv-ecm too.
  const bool ecm = system.has_ecm_view() && system.ecm_view().enabled();
  auto sim_args = args("sim");
  sim_args.insert(sim_args.end(), {"--await", std::string("camera,force,controller,ik,supervisor,evaluate,e2e") +
                                                  (ecm ? ",ecm" : "")});
  procs.push_back(std::make_unique<ChildProcess>(sim_args, dir + "/sim.log"));
  std::vector<std::string> services = {"camera", "force", "controller", "ik"};
  if (ecm) services.push_back("ecm");
  for (const std::string& s : services) {
    procs.push_back(std::make_unique<ChildProcess>(args(s), dir + "/" + s + ".log"));
  }
  auto sup = args("supervisor");
  sup.insert(sup.end(), {"--journal", dir + "/journal"});
  procs.push_back(std::make_unique<ChildProcess>(sup, dir + "/supervisor.log"));
  // The judge: writes summary.json into the run folder when the task ends (it exits then, 0 or 3).
  auto judge_args = args("evaluate");
  judge_args.insert(judge_args.end(),
                    {"--out", dir, "--scenario", name, "--max-sim-time", std::to_string(max_sim_s + 10.0)});
  ChildProcess judge(judge_args, dir + "/evaluate.log");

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
  rec.start_s = std::chrono::duration<double>(first_tick_wall - start).count();
  std::printf("[%s] security %s: %.2f s from start to the first tick, %.2f s of wall time after it\n", name.c_str(),
              secure ? "on" : "off", rec.start_s, rec.wall_s);
  // The judge ends by itself once it has every tick up to the end (give it the ticks still in flight).
  if (rec.done) rec.judge_exit = judge.Wait(60000ms);
  if (rec.judge_exit < 0) rec.judge_exit = judge.Kill();
  for (auto& proc : procs) EXPECT_EQ(proc->Kill(), 0) << name << ": a service did not stop cleanly (logs in " << dir << ")";
  const std::string json = ReadFile(dir + "/summary.json");
  rec.summary_read = !json.empty() && google::protobuf::util::JsonStringToMessage(json, &rec.summary).ok();
  EXPECT_TRUE(rec.summary_read) << name << ": no summary.json from hfv-evaluate (log " << dir << "/evaluate.log)";
  return rec;
}

// ----- the bar, recomputed here --------------------------------------------------------------------------
// A second implementation, deliberately written apart from common/metrics (flat sample lists instead of a tick
// walk, its own sphere projection), of the bar's definitions: per attempt (a SERVO tick whose previous tick is
// not a SERVO or HOLD tick of the same spot) its first contact (f > 0.1 f_d, at least 0.05 N) and its contact up
// to the retract; bounces per attempt; on the spot's last attempt with a contact the settled contact (after the
// last sample outside f_d +- 10 %), its mean |f - f_d|, the worst placement in the spot's tangent plane and the
// worst tool axis against the true inward normal over its ticks, the image error at its last tick; the peak over
// every tick naming the spot.

struct Figures {
  bool sutured = false, contact = false, settled = false, meets_bar = false;
  uint32_t attempts = 0, bounces = 0;
  double peak_n = 0.0, peak_tangential_n = 0.0, settle_s = 0.0, mean_error_n = 0.0, placement_mm = 0.0,
         axis_deg = 0.0, image_px = 0.0, servo_px_reported = 0.0;
};

struct Recomputed {
  std::vector<Figures> spots;
  uint64_t ticks_total = 0, ticks_recorded = 0;
};

// The analytic image of a sphere's centre (centred px): in normalised coordinates (c_x c_z, c_y c_z) / (c_z^2 - r^2).
Eigen::Vector2d SphereCentrePx(const hfv::camera::Intrinsics& k, const Eigen::Vector3d& c, double r) {
  const double d = c.z() * c.z() - r * r;
  return {k.fx_px * c.x() * c.z() / d, k.fy_px * c.y() * c.z() / d};
}

Recomputed Recompute(const Recording& rec, const hfv::config::System& system, const hfv::model::Scene& scene) {
  struct Tick {
    const msg::GroundTruth* gt;
    double t_s;  // sim time of the tick's last sample
    int spot;
    uint32_t phase;
    const uint32_t* spot_status;
    double servo_px;
  };
  std::vector<Tick> ticks;
  const msg::TaskState* task = nullptr;
  auto it = rec.task.begin();
  static const uint32_t kNoStatus[8] = {};
  for (const auto& [tick, gt] : rec.truth) {
    if (tick > rec.done_tick) break;
    while (it != rec.task.end() && it->first <= tick) task = &(it++)->second;
    const auto c = rec.control.find(tick);
    ticks.push_back({&gt, gt.header().stamp_ns() * 1e-9, task ? task->current_spot() : -1,
                     task ? task->phase() : msg::PHASE_INIT, task ? task->spots().data() : kNoStatus,
                     c == rec.control.end() ? 0.0 : c->second.servo_error_px_rms()});
  }
  Recomputed out;
  out.ticks_total = rec.done_tick + 1;
  out.ticks_recorded = ticks.size();
  const double f_d = system.task().f_d_n(), dt = system.sim().physics_step_s();
  const double contact_f = std::max(0.1 * f_d, 0.05);
  const uint32_t visit = system.task().spots_to_visit() == 0 ? scene.truth.X_WS.size() : system.task().spots_to_visit();
  const Eigen::Isometry3d X_CW = scene.X_WC.inverse();
  for (uint32_t i = 0; i < visit; ++i) {
    Figures fig;
    const Eigen::Isometry3d& X_WS = scene.truth.X_WS[i];
    struct Sample {
      double f, t;
      size_t k;
    };
    std::vector<Sample> judged;  // the last contact found
    for (size_t k = 0; k < ticks.size(); ++k) {
      const Tick& tk = ticks[k];
      if (tk.spot_status[i] == msg::SPOT_DONE) fig.sutured = true;
      if (tk.spot != static_cast<int>(i)) continue;
      const uint32_t n = tk.gt->sample_count();
      for (uint32_t j = 0; j < n; ++j) fig.peak_n = std::max(fig.peak_n, tk.gt->normal_force_samples_n()[j]);
      fig.peak_tangential_n = std::max(fig.peak_tangential_n, tk.gt->peak_tangential_force_n());
      const bool continued = k > 0 && ticks[k - 1].spot == static_cast<int>(i) &&
                             (ticks[k - 1].phase == msg::PHASE_SERVO || ticks[k - 1].phase == msg::PHASE_HOLD);
      if (tk.phase != msg::PHASE_SERVO || continued) continue;
      // A new attempt: its samples up to the retract.
      fig.attempts++;
      std::vector<Sample> all;
      for (size_t m = k; m < ticks.size() && ticks[m].spot == static_cast<int>(i) &&
                         ticks[m].phase != msg::PHASE_RETRACT;
           ++m) {
        const uint32_t cnt = ticks[m].gt->sample_count();
        for (uint32_t j = 0; j < cnt; ++j) {
          all.push_back({ticks[m].gt->normal_force_samples_n()[j], ticks[m].t_s - (cnt - 1.0 - j) * dt, m});
        }
      }
      auto first = std::find_if(all.begin(), all.end(), [&](const Sample& x) { return x.f > contact_f; });
      if (first == all.end()) continue;
      std::vector<Sample> contact(first, all.end());
      for (size_t a = 0; a < contact.size();) {  // runs below the contact force
        size_t e = a;
        while (e < contact.size() && contact[e].f < contact_f) ++e;
        if (e - a > 5) fig.bounces++;
        a = e > a ? e : a + 1;
      }
      judged = std::move(contact);
      fig.contact = true;
    }
    if (fig.contact) {
      fig.servo_px_reported = ticks[judged.back().k].servo_px;
      size_t start = 0;
      for (size_t a = 0; a < judged.size(); ++a) {
        if (std::abs(judged[a].f - f_d) > 0.1 * f_d) start = a + 1;
      }
      fig.settled = start < judged.size();
      if (!fig.settled) {
        fig.settle_s = judged.back().t + dt - judged.front().t;
      } else {
        fig.settle_s = judged[start].t - judged.front().t;
        double sum = 0.0;
        for (size_t a = start; a < judged.size(); ++a) sum += std::abs(judged[a].f - f_d);
        fig.mean_error_n = sum / static_cast<double>(judged.size() - start);
        const Eigen::Vector3d z_S = X_WS.linear().col(2);
        for (size_t k = judged[start].k; k <= judged.back().k; ++k) {
          const msg::GroundTruth& g = *ticks[k].gt;
          const auto X_WT = hfv::frames::FromPositionQuaternion(g.X_WT_position_m().data(), g.X_WT_orientation_xyzw().data());
          const Eigen::Vector3d d = X_WT.translation() - X_WS.translation();
          fig.placement_mm = std::max(fig.placement_mm, 1e3 * (d - d.dot(z_S) * z_S).norm());
          const Eigen::Vector3d n_in = -Eigen::Vector3d(g.contact_normal_W()[0], g.contact_normal_W()[1], g.contact_normal_W()[2]);
          const Eigen::Vector3d tool_z = X_WT.linear().col(2);
          const double c = std::clamp(tool_z.dot(n_in) / (tool_z.norm() * n_in.norm()), -1.0, 1.0);
          fig.axis_deg = std::max(fig.axis_deg, std::acos(c) * 180.0 / M_PI);
        }
        const msg::GroundTruth& g = *ticks[judged.back().k].gt;
        // On the spot with the tool's own roll about the spot's z (the controller may roll the plate).
        const auto X_WT_end = hfv::frames::FromPositionQuaternion(g.X_WT_position_m().data(), g.X_WT_orientation_xyzw().data());
        const Eigen::Vector3d tool_x = X_WT_end.linear().col(0);
        const double roll = std::atan2(X_WS.linear().col(0).cross(tool_x).dot(z_S), X_WS.linear().col(0).dot(tool_x));
        const Eigen::Isometry3d X_WT_on =
            X_WS * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(0.0, 0.0, g.penetration_m());
        // The camera of that tick: the fixed one, or with a moving endoscope the true pose its image was taken from.
        const Eigen::Isometry3d X_CW_end =
            scene.ecm_moves
                ? hfv::frames::FromPositionQuaternion(g.X_WC_position_m().data(), g.X_WC_orientation_xyzw().data()).inverse()
                : X_CW;
        double sq = 0.0;
        for (size_t p = 0; p < 4; ++p) {
          const Eigen::Vector3d c_C =
              X_CW_end * (X_WT_on * scene.landmarks.CornersInTool(scene.landmarks.marker_height_m)[p]);
          const Eigen::Vector2d want = SphereCentrePx(scene.intrinsics, c_C, scene.landmarks.sphere_radius_m);
          sq += (want - Eigen::Vector2d(g.ee_landmarks_image_px()[2 * p], g.ee_landmarks_image_px()[2 * p + 1])).squaredNorm();
        }
        fig.image_px = std::sqrt(sq / 4.0);
      }
    }
    fig.meets_bar = fig.sutured && fig.contact && fig.settled && fig.settle_s <= 2.0 && fig.mean_error_n <= 0.05 * f_d &&
                    fig.peak_n <= 1.2 * f_d && fig.bounces == 0 && fig.placement_mm <= 0.5 && fig.axis_deg <= 5.0;
    out.spots.push_back(fig);
  }
  return out;
}

/// Checks the run's own invariants and compares the judge's summary with the recomputation; returns the summary.
hfv::report::RunSummary Judge(const std::string& name, const Recording& rec) {
  const hfv::config::System system = hfv::config::LoadSystemConfig(rec.log_dir + "/config.pbtxt");
  const hfv::model::Scene scene(system);
  const hfv::report::RunSummary& r = rec.summary;
  std::printf("[%s] %llu ticks, %llu features (%llu valid); hfv-evaluate exited %d\n%s", name.c_str(),
              static_cast<unsigned long long>(rec.truth.size()), static_cast<unsigned long long>(rec.features),
              static_cast<unsigned long long>(rec.features_valid), rec.judge_exit,
              hfv::metrics::FormatTable(r).c_str());
  EXPECT_EQ(rec.features_from_oracle, 0u) << name << ": features came from the oracle";
  EXPECT_EQ(rec.features_not_pnp, 0u) << name << ": depths did not come from PnP";
  // The sim's force guard (sim.force_guard_n) never acts in these scenes: nothing comes near it.
  EXPECT_GT(rec.sim_statuses, 0u) << name;
  EXPECT_EQ(rec.force_limited, 0u) << name << ": the force guard cut back commands in a normal run";
  std::printf("[%s] force guard: %llu commands cut back\n", name.c_str(),
              static_cast<unsigned long long>(rec.force_limited));
  EXPECT_GT(rec.features, 0u);
  EXPECT_TRUE(rec.summary_read) << name;
  if (!rec.summary_read) return r;

  const Recomputed mine = Recompute(rec, system, scene);
  // Every tick judged, by the judge and by this recording.
  EXPECT_EQ(r.ticks_total(), mine.ticks_total) << name << ": the judge's run is not the run recorded here";
  EXPECT_EQ(r.ticks_judged(), r.ticks_total()) << name << ": the judge missed ticks";
  EXPECT_EQ(mine.ticks_recorded, mine.ticks_total) << name << ": this test's recording missed ticks";
  EXPECT_EQ(r.run_failed_bounds_size(), 0) << name << ": " << r.DebugString();
  EXPECT_EQ(rec.judge_exit, r.all_met_bar() ? 0 : 3) << name;
  EXPECT_EQ(static_cast<size_t>(r.spots_size()), mine.spots.size()) << name;
  if (static_cast<size_t>(r.spots_size()) != mine.spots.size()) return r;
  double worst = 0.0;
  for (size_t i = 0; i < mine.spots.size(); ++i) {
    const auto& s = r.spots(static_cast<int>(i));
    const Figures& f = mine.spots[i];
    const std::string at = name + " spot " + std::to_string(i);
    EXPECT_EQ(s.sutured(), f.sutured) << at;
    EXPECT_EQ(s.attempts(), f.attempts) << at;
    EXPECT_EQ(s.bounces(), f.bounces) << at;
    EXPECT_EQ(s.settled(), f.settled) << at;
    EXPECT_EQ(s.meets_bar(), f.meets_bar) << at << ": " << s.DebugString();
    // Sample times differ by the stamp's rounding to ns; the rest is the same arithmetic on the same doubles.
    auto near = [&](const char* what, double judge, double here, double tol) {
      EXPECT_NEAR(judge, here, tol) << at << ": " << what;
      worst = std::max(worst, std::abs(judge - here) / tol);
    };
    near("peak_force_n", s.peak_force_n(), f.peak_n, 1e-9);
    near("peak_tangential_force_n", s.peak_tangential_force_n(), f.peak_tangential_n, 1e-9);
    near("settle_s", s.settle_s(), f.settle_s, 1e-6);
    near("mean_force_error_n", s.mean_force_error_n(), f.mean_error_n, 1e-9);
    near("placement_error_mm", s.placement_error_mm(), f.placement_mm, 1e-6);
    near("axis_angle_deg", s.axis_angle_deg(), f.axis_deg, 1e-6);
    near("image_error_px", s.image_error_px(), f.image_px, 1e-6);
    near("servo_error_px_reported", s.servo_error_px_reported(), f.servo_px_reported, 1e-12);
  }
  std::printf("[%s] recomputed from the recording: %zu spots, every figure within tolerance of the judge's "
              "(worst at %.3g of its tolerance); %llu of %llu ticks judged, %llu recorded here\n",
              name.c_str(), mine.spots.size(), worst, static_cast<unsigned long long>(r.ticks_judged()),
              static_cast<unsigned long long>(r.ticks_total()), static_cast<unsigned long long>(mine.ticks_recorded));
  return r;
}

void ExpectBar(const std::string& name, const hfv::report::RunSummary& r) {
  EXPECT_TRUE(r.all_met_bar()) << name;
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

/// Every field of a sample as it goes on the wire (CDR).
std::vector<uint8_t> Cdr(const msg::GroundTruth& g) {
  msg::GroundTruthPubSubType type;
  auto* data = const_cast<msg::GroundTruth*>(&g);
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(data)());
  EXPECT_TRUE(type.serialize(data, &payload));
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

TEST(EndToEnd, DefaultSceneMeetsTheBarAndTwoRunsRecordTheSame) {
  const Recording a = RunScenario("default_a", "", 300.0);
  ASSERT_TRUE(a.done) << "logs in " << a.log_dir;
  ExpectBar("default", Judge("default", a));
  // The same scene with DDS Security off: the same run, bit for bit.
  const Recording b = RunScenario("default_b", "", 300.0, /*secure=*/false);
  ASSERT_TRUE(b.done);
  EXPECT_EQ(a.done_tick, b.done_tick);
  size_t differing = 0;
  for (const auto& [tick, ga] : a.truth) {
    if (tick > a.done_tick) break;
    auto gb = b.truth.find(tick);
    if (gb == b.truth.end() || Cdr(ga) != Cdr(gb->second)) differing++;
  }
  EXPECT_EQ(differing, 0u) << "lockstep runs with security on and off differ at " << differing << " ticks";
  std::printf("[determinism] security on vs off: %llu ticks of ground truth compared byte for byte, %zu differ\n",
              static_cast<unsigned long long>(a.done_tick + 1), differing);
  std::printf("[security] start to first tick: %.2f s on, %.2f s off; run after it: %.2f s on, %.2f s off\n",
              a.start_s, b.start_s, a.wall_s, b.wall_s);
}

// The moving endoscope's scenes (configs/scenarios): spots that no single view holds, and a camera that starts
// pointed off the work. hfv-ecm moves the camera; every spot meets the bar, judged from ground truth with the true
// camera of each tick; two lockstep runs of the wide line record the same ground truth, byte for byte.
TEST(EndToEnd, MovingEndoscopeScenesMeetTheBarAndRepeat) {
  const std::string wide = ReadFile("configs/scenarios/wide_line_9.pbtxt");
  const Recording a = RunScenario("wide_line_9_a", wide, 300.0);
  ASSERT_TRUE(a.done) << "logs in " << a.log_dir;
  const hfv::report::RunSummary ja = Judge("wide_line_9", a);
  EXPECT_EQ(ja.spots_total(), 9u);
  ExpectBar("wide_line_9", ja);
  const Recording b = RunScenario("wide_line_9_b", wide, 300.0);
  ASSERT_TRUE(b.done) << "logs in " << b.log_dir;
  EXPECT_EQ(a.done_tick, b.done_tick);
  size_t differing = 0, camera_moved = 0;
  for (const auto& [tick, ga] : a.truth) {
    if (tick > a.done_tick) break;
    auto gb = b.truth.find(tick);
    if (gb == b.truth.end() || Cdr(ga) != Cdr(gb->second)) differing++;
    if (std::abs(ga.X_WC_position_m()[0] - a.truth.begin()->second.X_WC_position_m()[0]) > 0.005) camera_moved++;
  }
  EXPECT_EQ(differing, 0u) << "two lockstep runs of wide_line_9 differ at " << differing << " ticks";
  EXPECT_GT(camera_moved, 100u) << "the camera never moved 5 mm";
  std::printf("[moving endoscope] wide_line_9: 9 spots, %llu ticks compared byte for byte, %zu differ; the camera "
              "was more than 5 mm (in x_W) from its start on %zu ticks\n",
              static_cast<unsigned long long>(a.done_tick + 1), differing, camera_moved);
  const Recording c = RunScenario("curved_8_off_centre", ReadFile("configs/scenarios/curved_8_off_centre.pbtxt"), 300.0);
  ASSERT_TRUE(c.done) << "logs in " << c.log_dir;
  const hfv::report::RunSummary jc = Judge("curved_8_off_centre", c);
  EXPECT_EQ(jc.spots_total(), 8u);
  ExpectBar("curved_8_off_centre", jc);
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
    // The vision-only baseline as configs/scenarios/vision_only.pbtxt defines it: the told plate height, not
    // a learned one (with a learned height the image law alone would park the tip on the skin).
    const Recording vision = RunScenario(std::string("vision_") + name,
                                         one_spot + height +
                                             "controller { force_mode: NONE marker_height_accept_sigma_m: 0 }\n",
                                         120.0);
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
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}, {"--pki", &g_pki}},
                                   "e2e_test --domain N --bin BUILD/services --pki DIR")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
