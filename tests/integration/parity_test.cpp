// The report-parity profile end to end (label parity; domain 130): `deploy/demo --profile parity` as a user runs
// it (supervisord, the six services, hfv-record, hfv-evaluate, hfv-report) in lockstep, then the run folder is
// judged here from its recording (run.mcap, decoded with the generated types), its config, the supervisor's
// journal and the summary. The whole procedure runs, all 4 visited spots: about 17 minutes of sim time, 210-250 s
// of wall time on this shared 2-core machine (x4-x5 with another build beside it), which the default suite can
// afford, so the test does not cut the run to its first spots; lockstep makes every figure below exact, so they
// are asserted.
//
// What the procedure does, checked from the recording:
// - deploy/demo exits 0 (its parity outcome) and the task ends DONE with the 4 visited spots stitched; the fifth
//   quartet of the scene is never visited;
// - spots are visited in order 0, 1, 2, 3, each once (one attempt, one contiguous stretch of ticks, no hold);
// - each spot is reached by the profile's own exit: its SERVO ends within two ticks of the first controller
//   status at or under task.servo_error_threshold_px (3 px), and stays under it for the task.dwell_s it dwells
//   before STITCH (the journal: one stitching and one stitched record per spot, no abort, run_done);
// - the features are the oracle's (projected ground truth, equal to the sim's ee_landmarks_image_px of the tick)
//   with depths from the sim, and the image error |s_d - s| recomputed from hfv/features and hfv/spot_targets
//   equals what the controller reports;
// - no contact force target: task.f_d_n = 0, every SERVO status has f_d = force_error_n + force_n = 0, and the
//   true normal force stays under 0.01 N (the last spot grazes the skin with about 7 mN);
// - the landmark colours: on hfv/landmark_colours each visited quartet goes idle -> target (red) when its spot is
//   selected -> done (green) when it is stitched, never back, spot i+1 red only once spot i is green; and in the
//   recorded camera frames (hfv-record's snapshots at tick 0 and at each touchdown and stitch) the quartets'
//   spheres have those colours (yellow, red, green);
// - the figures the README quotes (docs/CLAIMS.md): time per spot (selection to stitch) 95-135 s, the run 16-18
//   minutes of sim time to DONE, final servo error |s* - s| 2.7-3 px and image error |s_d - s| 1.2-3 px (at the
//   end of each dwell), recomputed here; the time per spot equals the summary's (hfv-evaluate judges no settled contact in
//   this profile, so its image and servo errors are not filled in).
// Usage: parity_test --domain N --build BUILD_DIR [--run-dir DIR] (with --run-dir: judge that existing run
// folder instead of running deploy/demo).
#include <gtest/gtest.h>
#include <google/protobuf/util/json_util.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <stdlib.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "camera/pinhole.hpp"
#include "child_process.hpp"
#include "config/system_config.hpp"
#include "dds/decode.hpp"
#include "dds/topics.hpp"
#include "hfv/report/summary.pb.h"
#include "journal/journal.hpp"
#include "mcap/mcap.hpp"
#include "model/model.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

int g_domain = 130;
std::string g_build, g_run_dir;

constexpr int kVisited = 4;  // the profile visits 4 of its 5 quartets

struct TruthRow {
  double sim_s = 0.0, peak_force_n = 0.0;
  std::array<double, 8> ee_image_px{};
};
struct FeaturesRow {
  std::array<double, 8> s_px{};
  bool valid = false, from_oracle = false;
  uint32_t depth_source = 0;
};
struct Frame {
  uint64_t tick = 0;
  int width = 0, height = 0, step = 0;
  std::vector<uint8_t> rgb;
};

/// What the run folder's recording holds, per tick (the last sample of a tick wins).
struct Recording {
  std::map<uint64_t, TruthRow> truth;
  std::map<uint64_t, msg::TaskState> task;
  std::map<uint64_t, msg::ControlStatus> control;
  std::map<uint64_t, FeaturesRow> features;
  std::map<uint64_t, std::array<std::array<double, 8>, 8>> s_d;  // tick -> spot -> s_d
  std::map<uint64_t, std::array<bool, 8>> s_d_valid;
  std::vector<msg::LandmarkColours> colours;  // in recording order
  std::vector<Frame> frames;
  uint64_t undecodable = 0;
};

template <class PST>
bool Decode(const hfv::mcap::Message& m, typename PST::type* out) {
  return hfv::dds::DeserializeBytes<PST>(m.data.data(), m.data.size(), *out);
}

Recording ReadRecording(const std::string& path) {
  Recording rec;
  auto image = std::make_unique<msg::CameraImage>();
  hfv::mcap::ReadFile(path, {}, [&](const hfv::mcap::Message& m, const hfv::mcap::Channel& c) {
    const std::string& t = c.topic;
    bool ok = true;
    if (t == topics::kGroundTruth) {
      msg::GroundTruth g;
      if ((ok = Decode<msg::GroundTruthPubSubType>(m, &g))) {
        TruthRow& r = rec.truth[g.header().tick()];
        r.sim_s = g.header().stamp_ns() * 1e-9;
        r.peak_force_n = g.peak_normal_force_n();
        std::copy(g.ee_landmarks_image_px().begin(), g.ee_landmarks_image_px().end(), r.ee_image_px.begin());
      }
    } else if (t == topics::kTaskState) {
      msg::TaskState s;
      if ((ok = Decode<msg::TaskStatePubSubType>(m, &s))) rec.task[s.header().tick()] = s;
    } else if (t == topics::kControlStatus) {
      msg::ControlStatus s;
      if ((ok = Decode<msg::ControlStatusPubSubType>(m, &s))) rec.control[s.header().tick()] = s;
    } else if (t == topics::kFeatures) {
      msg::Features f;
      if ((ok = Decode<msg::FeaturesPubSubType>(m, &f))) {
        FeaturesRow& r = rec.features[f.header().tick()];
        std::copy(f.s_px().begin(), f.s_px().end(), r.s_px.begin());
        r.valid = f.valid();
        r.from_oracle = f.from_oracle();
        r.depth_source = f.depth_source();
      }
    } else if (t == topics::kSpotTargets) {
      msg::SpotTargets s;
      if ((ok = Decode<msg::SpotTargetsPubSubType>(m, &s))) {
        auto& row = rec.s_d[s.header().tick()];
        auto& valid = rec.s_d_valid[s.header().tick()];
        valid.fill(false);
        for (uint32_t j = 0; j < std::min<uint32_t>(s.count(), msg::kMaxSpots); ++j) {
          const msg::SpotTarget& st = s.spots()[j];
          if (st.spot_id() >= 8) continue;
          std::copy(st.s_d_px().begin(), st.s_d_px().end(), row[st.spot_id()].begin());
          valid[st.spot_id()] = st.valid();
        }
      }
    } else if (t == topics::kLandmarkColours) {
      msg::LandmarkColours lc;
      if ((ok = Decode<msg::LandmarkColoursPubSubType>(m, &lc))) rec.colours.push_back(lc);
    } else if (t == topics::kImage) {
      if ((ok = Decode<msg::CameraImagePubSubType>(m, image.get()))) {
        Frame f;
        f.tick = image->header().tick();
        f.width = static_cast<int>(image->width());
        f.height = static_cast<int>(image->height());
        f.step = static_cast<int>(image->step());
        f.rgb.assign(image->data().begin(), image->data().begin() + static_cast<size_t>(f.step) * f.height);
        rec.frames.push_back(std::move(f));
      }
    }
    if (!ok) rec.undecodable++;
  });
  return rec;
}

/// The RMS over the 4 points of their distance in the image, as hfv-controller reports its errors.
double RmsDiff(const std::array<double, 8>& a, const std::array<double, 8>& b) {
  double sum = 0.0;
  for (int k = 0; k < 8; ++k) sum += (a[k] - b[k]) * (a[k] - b[k]);
  return std::sqrt(sum / 4.0);
}

/// The task state in force at `tick` (the newest at or before it), or nullptr.
const msg::TaskState* TaskAt(const Recording& rec, uint64_t tick) {
  auto it = rec.task.upper_bound(tick);
  if (it == rec.task.begin()) return nullptr;
  return &std::prev(it)->second;
}

/// The colour a rendered sphere has at its centre: 'y' idle (yellow), 'r' target (red), 'g' done (green), '?'.
char SphereColour(const Frame& f, const hfv::camera::Vec2& centre) {
  const int u = static_cast<int>(std::lround(centre.x())), v = static_cast<int>(std::lround(centre.y()));
  if (u < 1 || v < 1 || u + 1 >= f.width || v + 1 >= f.height) return '?';
  double r = 0, g = 0, b = 0;
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const uint8_t* p = &f.rgb[static_cast<size_t>(v + dv) * f.step + 3 * static_cast<size_t>(u + du)];
      r += p[0];
      g += p[1];
      b += p[2];
    }
  }
  r /= 9;
  g /= 9;
  b /= 9;
  if (r > 120 && g > 90 && b < 0.5 * g) return 'y';
  if (r > 100 && g < 0.4 * r && b < 0.4 * r) return 'r';
  if (g > 80 && r < 0.5 * g && b < 0.5 * g) return 'g';
  return '?';
}

TEST(Parity, ReportProcedureRunsToItsEnd) {
  std::string dir = g_run_dir;
  const auto wall_start = std::chrono::steady_clock::now();
  if (dir.empty()) {
    dir = hfv::testing::FreshDir("/tmp/hfv_parity_" + std::to_string(getpid()));
    ChildProcess demo({"deploy/demo", "--no-build", "--profile", "parity", "--domain", std::to_string(g_domain),
                       "--out", dir},
                      dir + ".demo.log");
    const int rc = demo.Wait(1500s);
    const std::string log = ReadFile(dir + ".demo.log");
    ASSERT_EQ(rc, 0) << "deploy/demo --profile parity; its output:\n"
                     << (log.size() > 6000 ? log.substr(log.size() - 6000) : log) << "\nlogs in " << dir << "/logs";
    std::printf("%s", log.substr(log.find("spot sutured") == std::string::npos ? 0 : log.find("spot sutured")).c_str());
  }
  const double demo_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();

  const hfv::config::System system = hfv::config::LoadSystemConfig(dir + "/config.pbtxt");
  const hfv::model::Scene scene(system);
  const double thr = system.task().servo_error_threshold_px();
  const double tick_s = scene.tick_s;
  EXPECT_EQ(system.name(), "parity");
  EXPECT_EQ(system.task().f_d_n(), 0.0) << "the profile asks for no contact force";
  EXPECT_EQ(system.task().spots_to_visit(), static_cast<uint32_t>(kVisited));
  EXPECT_EQ(scene.X_WS.size(), 5u) << "5 quartets defined";
  EXPECT_DOUBLE_EQ(thr, 3.0);

  hfv::report::RunSummary summary;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(ReadFile(dir + "/summary.json"), &summary).ok());
  EXPECT_EQ(summary.end_phase(), "DONE");
  EXPECT_EQ(summary.spots_total(), static_cast<uint32_t>(kVisited));
  EXPECT_EQ(summary.spots_sutured(), static_cast<uint32_t>(kVisited));
  EXPECT_EQ(summary.desired_force_n(), 0.0);

  const Recording rec = ReadRecording(dir + "/run.mcap");
  EXPECT_EQ(rec.undecodable, 0u);
  ASSERT_FALSE(rec.truth.empty());
  ASSERT_FALSE(rec.task.empty());

  // The end: the first task state DONE.
  uint64_t done_tick = 0;
  bool done = false;
  for (const auto& [tick, t] : rec.task) {
    ASSERT_NE(t.phase(), msg::PHASE_FAULT) << "tick " << tick;
    if (t.phase() == msg::PHASE_DONE) {
      done_tick = tick;
      done = true;
      EXPECT_EQ(t.done_count(), static_cast<uint32_t>(kVisited));
      EXPECT_EQ(t.failed_count(), 0u);
      break;
    }
  }
  ASSERT_TRUE(done) << "the task never reached DONE";
  // Every tick up to the end is recorded (ground truth, features, control status): nothing below is guessed.
  EXPECT_EQ(rec.truth.begin()->first, 0u);
  EXPECT_GE(rec.truth.rbegin()->first, done_tick);
  for (uint64_t tick = 0; tick <= done_tick; ++tick) {
    ASSERT_TRUE(rec.truth.count(tick)) << "no ground truth of tick " << tick;
    ASSERT_TRUE(rec.features.count(tick)) << "no features of tick " << tick;
    ASSERT_TRUE(rec.control.count(tick)) << "no control status of tick " << tick;
  }
  const double run_s = rec.truth.at(done_tick).sim_s;

  // Oracle features with the sim's depths, the image error recomputed, f_d = 0, no contact force.
  double peak_force = 0.0;
  uint64_t not_oracle = 0, not_truth_depth = 0, invalid = 0, s_differs = 0, f_d_nonzero = 0, error_differs = 0;
  double worst_error_diff = 0.0;
  for (uint64_t tick = 0; tick <= done_tick; ++tick) {
    const TruthRow& g = rec.truth.at(tick);
    const FeaturesRow& f = rec.features.at(tick);
    peak_force = std::max(peak_force, g.peak_force_n);
    if (!f.from_oracle) not_oracle++;
    if (f.depth_source != msg::DEPTH_TRUTH) not_truth_depth++;
    if (!f.valid) invalid++;
    if (f.s_px != g.ee_image_px) s_differs++;
    const msg::ControlStatus& c = rec.control.at(tick);
    if (c.mode() != msg::MODE_SERVO || c.target_spot() < 0) continue;
    if (std::abs(c.force_error_n() + c.force_n()) > 1e-12) f_d_nonzero++;
    auto sd = rec.s_d.find(tick);
    if (sd == rec.s_d.end() || !rec.s_d_valid.at(tick)[c.target_spot()]) continue;
    const double e = RmsDiff(sd->second[c.target_spot()], f.s_px);
    worst_error_diff = std::max(worst_error_diff, std::abs(e - c.image_error_px_rms()));
    if (std::abs(e - c.image_error_px_rms()) > 1e-6) error_differs++;
  }
  EXPECT_EQ(not_oracle, 0u) << "features not from the oracle";
  EXPECT_EQ(not_truth_depth, 0u) << "depths not from the sim";
  EXPECT_EQ(invalid, 0u) << "invalid features";
  EXPECT_EQ(s_differs, 0u) << "features that are not the sim's projected landmarks of their tick";
  EXPECT_EQ(f_d_nonzero, 0u) << "SERVO ticks with f_d = force_error_n + force_n != 0";
  EXPECT_EQ(error_differs, 0u) << "recomputed |s_d - s| differs from the controller's (worst " << worst_error_diff
                               << " px)";
  EXPECT_LT(peak_force, 0.01) << "the true normal force";
  std::printf("peak true normal force over the run: %.4f N\n", peak_force);

  // Spots in order, each once, each by its own exit.
  std::vector<int> order;
  for (uint64_t tick = 0; tick <= done_tick; ++tick) {
    const msg::TaskState* t = TaskAt(rec, tick);
    if (t == nullptr || t->current_spot() < 0) continue;
    if (order.empty() || order.back() != t->current_spot()) order.push_back(t->current_spot());
  }
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3})) << "the spots were not visited in order, each once";

  const msg::TaskState& last = rec.task.at(done_tick);
  EXPECT_EQ(last.spots()[4], msg::SPOT_PENDING) << "the fifth quartet was visited";
  std::printf("\nspot  selected_s  exit_tick  exit_servo_px  dwell_s  final_servo_px  final_image_px  time_to_done_s\n");
  std::array<uint64_t, kVisited> first_named{}, dwell_begin{}, done_at{};
  for (int i = 0; i < kVisited; ++i) {
    uint64_t named = UINT64_MAX, servo_end = UINT64_MAX, dwell = UINT64_MAX, stitch = UINT64_MAX, marked = UINT64_MAX;
    uint64_t exit_tick = UINT64_MAX;  // first SERVO status of the spot at or under the threshold
    bool held = false;
    for (uint64_t tick = 0; tick <= done_tick; ++tick) {
      const msg::TaskState* t = TaskAt(rec, tick);
      if (t == nullptr) continue;
      if (marked == UINT64_MAX && t->spots()[i] == msg::SPOT_DONE) marked = tick;
      if (t->current_spot() != i) continue;
      if (named == UINT64_MAX) named = tick;
      if (t->phase() == msg::PHASE_HOLD) held = true;
      if (t->phase() == msg::PHASE_SERVO) {
        servo_end = tick;
        const msg::ControlStatus& c = rec.control.at(tick);
        if (exit_tick == UINT64_MAX && c.target_spot() == i && c.servo_error_px_rms() <= thr) exit_tick = tick;
      }
      if (t->phase() == msg::PHASE_CONTACT_DWELL && dwell == UINT64_MAX) dwell = tick;
      if (t->phase() == msg::PHASE_STITCH && stitch == UINT64_MAX) stitch = tick;
    }
    ASSERT_NE(named, UINT64_MAX) << "spot " << i << " never selected";
    ASSERT_NE(dwell, UINT64_MAX) << "spot " << i << ": no dwell";
    ASSERT_NE(stitch, UINT64_MAX) << "spot " << i << ": no stitch";
    ASSERT_NE(marked, UINT64_MAX) << "spot " << i << " never marked done";
    ASSERT_NE(exit_tick, UINT64_MAX) << "spot " << i << ": the servo error never came under " << thr << " px";
    EXPECT_FALSE(held) << "spot " << i << ": held";
    EXPECT_EQ(last.attempts()[i], 1u) << "spot " << i;
    EXPECT_LT(named, dwell);
    EXPECT_LT(dwell, stitch);
    EXPECT_LE(stitch, marked);
    // The exit: SERVO ends (the supervisor steps on the previous tick's status) within 2 ticks of the first status
    // under the threshold, and the error stays under it for the dwell.
    EXPECT_GT(dwell, exit_tick) << "spot " << i;
    EXPECT_LE(dwell, exit_tick + 2) << "spot " << i << ": SERVO went on after the error came under " << thr << " px";
    EXPECT_EQ(servo_end + 1, dwell) << "spot " << i;
    double dwell_worst = 0.0;
    for (uint64_t tick = dwell - 1; tick + 1 < stitch; ++tick) {
      dwell_worst = std::max(dwell_worst, rec.control.at(tick).servo_error_px_rms());
    }
    EXPECT_LE(dwell_worst, thr) << "spot " << i << ": the error left the threshold during the dwell";
    const double dwell_s = static_cast<double>(stitch - dwell) * tick_s;
    EXPECT_GE(dwell_s + tick_s + 1e-9, system.task().dwell_s()) << "spot " << i;
    EXPECT_LE(dwell_s, system.task().dwell_s() + 2 * tick_s) << "spot " << i << ": the dwell did not end on time";
    // The final errors, at the dwell's last status: the servo error |s* - s| the exit reads (s* = s_d when no
    // force is measured) and the image error |s_d - s|, recomputed from the recorded features and spot targets.
    const uint64_t final_tick = stitch - 1;
    ASSERT_TRUE(rec.s_d.count(final_tick) && rec.s_d_valid.at(final_tick)[i]) << "spot " << i;
    const double final_image = RmsDiff(rec.s_d.at(final_tick)[i], rec.features.at(final_tick).s_px);
    const double final_servo = rec.control.at(final_tick).servo_error_px_rms();
    const double spot_s = rec.truth.at(marked).sim_s - rec.truth.at(named).sim_s;
    std::printf("%-4d  %10.2f  %9llu  %13.3f  %7.2f  %14.3f  %14.3f  %14.2f\n", i, rec.truth.at(named).sim_s,
                static_cast<unsigned long long>(exit_tick), rec.control.at(exit_tick).servo_error_px_rms(), dwell_s,
                final_servo, final_image, spot_s);
    first_named[i] = named;
    dwell_begin[i] = dwell;
    done_at[i] = marked;
    // The same figures as the summary's (hfv-evaluate's, live).
    if (i < summary.spots_size()) {
      EXPECT_NEAR(summary.spots(i).time_to_done_s(), spot_s, 1e-6) << "spot " << i;
      // (The judge reports the controller's servo error at the end of a contact; f_d = 0 makes none, so the
      // summary's servo_error_px_reported is not this figure.)
      EXPECT_EQ(summary.spots(i).attempts(), 1u) << "spot " << i;
    }
    // The figures the README quotes.
    EXPECT_GE(spot_s, 95.0) << "spot " << i << ": time from selection to stitch";
    EXPECT_LE(spot_s, 135.0) << "spot " << i << ": time from selection to stitch";
    EXPECT_GE(final_servo, 2.7) << "spot " << i << ": final servo error";
    EXPECT_LE(final_servo, thr) << "spot " << i << ": final servo error";
    EXPECT_GE(final_image, 1.2) << "spot " << i << ": final image error";
    EXPECT_LE(final_image, thr) << "spot " << i << ": final image error";
  }
  std::printf("run: %.2f s of sim time to DONE (%.1f min); deploy/demo %.1f s of wall time, the loop x%.1f real "
              "time (summary)\n",
              run_s, run_s / 60.0, demo_wall_s, summary.real_time_factor());
  EXPECT_GE(run_s, 16.0 * 60.0);
  EXPECT_LE(run_s, 18.0 * 60.0);

  // The journal: each spot stitched once, no abort, run_done.
  {
    const auto j = hfv::journal::ReadJournal(dir + "/journal/journal.hfvj");
    std::map<uint32_t, int> stitching, stitched;
    int aborts = 0;
    bool run_done = false;
    for (const auto& r : j.records) {
      if (r.has_stitching()) stitching[r.stitching().spot()]++;
      if (r.has_stitched()) stitched[r.stitched().spot()]++;
      if (r.has_spot_aborted()) aborts++;
      if (r.has_run_done()) run_done = true;
    }
    EXPECT_TRUE(run_done);
    EXPECT_EQ(aborts, 0);
    for (int i = 0; i < kVisited; ++i) {
      EXPECT_EQ(stitching[i], 1) << "spot " << i;
      EXPECT_EQ(stitched[i], 1) << "spot " << i;
    }
    EXPECT_EQ(stitched.size(), static_cast<size_t>(kVisited));
  }

  // Colours on hfv/landmark_colours: idle -> target (red) at selection -> done (green) at the stitch, never back.
  ASSERT_FALSE(rec.colours.empty());
  for (int i = 0; i < 5; ++i) {
    std::string seq;  // the distinct statuses in order: "PTD" for a visited spot, "P" for the fifth
    uint64_t target_tick = UINT64_MAX, done_colour_tick = UINT64_MAX;
    for (const msg::LandmarkColours& c : rec.colours) {
      if (c.header().tick() > done_tick) break;
      const uint32_t s = static_cast<uint32_t>(i) < c.spot_count() ? c.spots()[i] : msg::SPOT_PENDING;
      const char ch = s == msg::SPOT_PENDING ? 'P' : s == msg::SPOT_TARGET ? 'T' : s == msg::SPOT_DONE ? 'D' : 'F';
      if (seq.empty() || seq.back() != ch) seq += ch;
      if (ch == 'T' && target_tick == UINT64_MAX) target_tick = c.header().tick();
      if (ch == 'D' && done_colour_tick == UINT64_MAX) done_colour_tick = c.header().tick();
    }
    if (i >= kVisited) {
      EXPECT_EQ(seq, "P") << "the fifth quartet's colours";
      continue;
    }
    EXPECT_EQ(seq, "PTD") << "spot " << i << "'s colours (P idle, T red, D green)";
    EXPECT_LE(target_tick, first_named[i] + 1) << "spot " << i << " red late";
    EXPECT_GE(target_tick + 1, first_named[i]) << "spot " << i << " red early";
    EXPECT_LE(done_colour_tick, done_at[i] + 1) << "spot " << i << " green late";
    EXPECT_GE(done_colour_tick + 1, done_at[i]) << "spot " << i << " green early";
  }

  // Colours in the rendered frames: each quartet's spheres at tick 0 (all yellow), at each visited spot's
  // touchdown (the dwell: red) and at its stitch (green), the others as their status was.
  const hfv::camera::PinholeCamera camera(scene.intrinsics);
  const hfv::frames::Pose X_CW = scene.X_WC.inverse();
  auto expected = [&](int spot, uint64_t tick) {
    if (spot >= kVisited || tick < first_named[spot]) return 'y';
    return tick < done_at[spot] ? 'r' : 'g';
  };
  int frames_judged = 0;
  std::string report;
  for (const Frame& f : rec.frames) {
    if (f.tick > done_tick) continue;
    bool wanted = f.tick == 0;
    for (int i = 0; i < kVisited; ++i) wanted = wanted || f.tick == dwell_begin[i] || f.tick == done_at[i];
    // hfv-record keeps the first frame after each event: within a tick or two of it.
    for (int i = 0; i < kVisited; ++i) {
      wanted = wanted || (f.tick > dwell_begin[i] && f.tick <= dwell_begin[i] + 2) ||
               (f.tick > done_at[i] && f.tick <= done_at[i] + 2);
    }
    if (!wanted) continue;
    frames_judged++;
    report += "tick " + std::to_string(f.tick) + ":";
    for (int i = 0; i < 5; ++i) {
      const char want = expected(i, f.tick);
      int right = 0, wrong = 0;
      std::string seen;
      for (hfv::frames::Vec3 p : scene.landmarks.SkinCornersInWorld(scene.X_WS[i])) {
        p.z() += scene.landmarks.sphere_radius_m;  // the spheres rest on the skin
        hfv::camera::SphereImage img;
        ASSERT_EQ(hfv::camera::ProjectSphere(camera, X_CW * p, scene.landmarks.sphere_radius_m, &img),
                  hfv::camera::SphereStatus::kOk);
        const char c = SphereColour(f, img.centre_px);
        seen += c;
        if (c == want) right++;
        if (c != want && c != '?') wrong++;  // '?': covered by the tool, or shaded out
      }
      report += " " + seen;
      EXPECT_GE(right, 2) << "tick " << f.tick << ", quartet " << i << ": expected '" << want << "', saw " << seen;
      EXPECT_EQ(wrong, 0) << "tick " << f.tick << ", quartet " << i << ": expected '" << want << "', saw " << seen;
    }
    report += "\n";
  }
  std::printf("sphere colours in the recorded frames (quartets 0-4; y idle, r target, g done, ? covered):\n%s",
              report.c_str());
  EXPECT_GE(frames_judged, 1 + 2 * kVisited) << "frames at tick 0 and at each touchdown and stitch";

  if (g_run_dir.empty() && !HasFailure()) {
    // The recording is about 235 MB: kept only when the test fails.
    std::error_code ec;
    std::filesystem::remove(dir + "/run.mcap", ec);
    std::filesystem::remove_all(dir + "/report", ec);
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain,
                                   {{"--build", &g_build}, {"--run-dir", &g_run_dir, /*required=*/false}},
                                   "parity_test --domain N --build BUILD_DIR [--run-dir DIR]")) {
    return 2;
  }
  setenv("HFV_BUILD_DIR", g_build.c_str(), 1);  // deploy/demo --no-build runs this build's services
  return RUN_ALL_TESTS();
}
