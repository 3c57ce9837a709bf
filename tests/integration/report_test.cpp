// hfv-report on a real run (netns, domains 100..104): the six services, hfv-record and hfv-evaluate
// run the two-spot scene in lockstep into a run folder, as deploy/demo does; then hfv-report builds the page.
// - Every plot's data holds as many samples as the recording has for its topic (in the plot's scope), counted
//   here from the MCAP file with common/mcap and decoded with the file's own omgidl schemas (the report decodes
//   with the generated types): the CSV rows and the records gnuplot itself read (its `stats`) both match; the
//   per-spot feature plots split the feature stream without losing or duplicating a sample; the true force
//   values in the CSV are the recorded ones; one PNG per recorded camera frame, decodable, of the frame's size;
//   hfv-record's snapshot events kept a frame of each spot's touchdown and one with it done; the endoscope's
//   camera pose is the recorded X_EC put in W by the config's ecm.x_we, and the page says whether the ECM moved
//   as the recording does.
// - A second, short run on domain N+1 with the test commanding ECM/servo_jp each tick (as hfv-ecm would): the page
//   says the ECM moved, and the plotted camera position is X_WE FK(the plotted joints).
// - Headless Chromium (Debian's) renders report.html: exit 0, no console message but the page's own check,
//   which reports every figure loaded; the screenshot lands in --out-dir and is not blank.
// Usage: report_test --domain N --bin BUILD/services --out-dir DIR [--chromium PATH] (ctest passes them).
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include <hfv/msg/hfvPubSubTypes.h>

#include "child_process.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "service/heartbeat.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "frames/frames.hpp"
#include "mcap/mcap.hpp"
#include "mcap/omgidl.hpp"
#include "model/model.hpp"

namespace {

using hfv::testing::ChildProcess;
using namespace std::chrono_literals;

int g_domain = 100;
std::string g_bin, g_out_dir, g_chromium = "/usr/bin/chromium";
std::string g_run;  // the run folder

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

bool Exists(const std::string& p) {
  struct stat st {};
  return stat(p.c_str(), &st) == 0;
}

/// Data rows of a report CSV ('#' lines are its header).
std::vector<std::vector<double>> CsvRows(const std::string& path) {
  std::vector<std::vector<double>> rows;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<double> row;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) row.push_back(std::strtod(cell.c_str(), nullptr));
    rows.push_back(row);
  }
  return rows;
}

std::vector<int64_t> Counts(const std::string& path) {
  std::vector<int64_t> v;
  std::ifstream f(path);
  int64_t n = 0;
  while (f >> n) v.push_back(n);
  return v;
}

/// One recorded message, decoded with its channel's schema.
struct Decoded {
  std::map<std::string, double> fields;
  double Get(const std::string& path) const {
    auto it = fields.find(path);
    return it == fields.end() ? NAN : it->second;
  }
};

/// The recording as this test reads it: per topic, every message decoded from its omgidl schema.
std::map<std::string, std::vector<Decoded>> LoadRecording(const std::string& path) {
  const hfv::mcap::ReadSummary summary = hfv::mcap::ReadFile(path, {}, nullptr);
  std::map<uint16_t, std::unique_ptr<hfv::mcap::IdlModel>> models;
  for (const auto& [id, s] : summary.schemas) models[id] = std::make_unique<hfv::mcap::IdlModel>(s.data);
  std::map<std::string, std::vector<Decoded>> out;
  hfv::mcap::ReadFile(path, {}, [&](const hfv::mcap::Message& m, const hfv::mcap::Channel& c) {
    Decoded d;
    const auto& schema = summary.schemas.at(c.schema_id);
    for (const auto& f : hfv::mcap::DecodeCdr(*models.at(c.schema_id), schema.name, m.data.data(), m.data.size())) {
      if (!f.is_string) d.fields[f.path] = f.number;
    }
    out[c.topic].push_back(std::move(d));
  });
  return out;
}

/// What RunLoop saw.
struct LoopRun {
  int evaluate = -1, record = -1;
};

/// A lockstep run of the six services, hfv-record (with `record_extra`) and hfv-evaluate (with `evaluate_extra`)
/// on `domain` into `run`, which holds config.pbtxt, as deploy/demo does; `while_running`, when given, is called
/// until hfv-evaluate ends (it must return within a second). Every process is stopped before it returns.
LoopRun RunLoop(const std::string& run, int domain, const std::vector<std::string>& record_extra,
                const std::vector<std::string>& evaluate_extra, const std::function<void()>& while_running,
                const std::string& await_extra = "") {
  const std::string config = run + "/config.pbtxt", logs = run + "/logs/";
  auto args = [&](const std::string& service) {
    return std::vector<std::string>{g_bin + "/" + service + "/hfv-" + service, "--config", config, "--domain",
                                    std::to_string(domain), "--clock", "lockstep"};
  };
  std::vector<std::unique_ptr<ChildProcess>> procs;
  auto sim = args("sim");
  sim.insert(sim.end(), {"--await", "camera,force,controller,ik,supervisor,record,evaluate" + await_extra});
  procs.push_back(std::make_unique<ChildProcess>(sim, logs + "sim.log"));
  for (const char* s : {"camera", "force", "controller", "ik"}) {
    procs.push_back(std::make_unique<ChildProcess>(args(s), logs + s + ".log"));
  }
  auto sup = args("supervisor");
  sup.insert(sup.end(), {"--journal", run + "/journal"});
  procs.push_back(std::make_unique<ChildProcess>(sup, logs + "supervisor.log"));
  auto rec = args("record");
  rec.insert(rec.end(), {"--out", run + "/run.mcap"});
  rec.insert(rec.end(), record_extra.begin(), record_extra.end());
  ChildProcess record(rec, logs + "record.log");
  auto eval = args("evaluate");
  eval.insert(eval.end(), {"--out", run});
  eval.insert(eval.end(), evaluate_extra.begin(), evaluate_extra.end());
  ChildProcess evaluate(eval, logs + "evaluate.log");
  LoopRun r;
  const auto until = std::chrono::steady_clock::now() + 400s;
  while ((r.evaluate = evaluate.Wait(while_running ? 1ms : 1000ms)) == -1 && std::chrono::steady_clock::now() < until) {
    if (while_running) while_running();
  }
  evaluate.Kill();
  // hfv-record closes the file (summary, footer) on SIGTERM.
  r.record = record.Kill();
  for (auto& p : procs) p->Kill();
  return r;
}

class Report : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    g_run = hfv::testing::FreshDir("/tmp/hfv_report_test_" + std::to_string(getpid()));
    mkdir((g_run + "/logs").c_str(), 0755);
    const std::string config = g_run + "/config.pbtxt", logs = g_run + "/logs/";
    {
      ChildProcess merge({g_bin + "/config_tool/hfv-config", "merge", "--base", "configs/default.pbtxt", "--overlay",
                          "configs/scenarios/two_spots.pbtxt", "--out", config},
                         logs + "merge.log");
      ASSERT_EQ(merge.Wait(20000ms), 0) << Slurp(logs + "merge.log");
    }
    const auto start = std::chrono::steady_clock::now();
    const LoopRun run = RunLoop(g_run, g_domain, {"--snapshot-ticks", "0,300,900,1500", "--snapshot-events", "touchdown,done"},
                                {"--scenario", "two_spots", "--max-sim-time", "120"}, nullptr);
    ASSERT_TRUE(run.evaluate == 0 || run.evaluate == 3) << "hfv-evaluate: " << run.evaluate << "\n"
                                                        << Slurp(logs + "evaluate.log");
    EXPECT_EQ(run.record, 0) << Slurp(logs + "record.log");
    const auto ran = std::chrono::steady_clock::now();
    ChildProcess report({g_bin + "/report/hfv-report", g_run}, logs + "report.log");
    ASSERT_EQ(report.Wait(180000ms), 0) << Slurp(logs + "report.log");
    const auto reported = std::chrono::steady_clock::now();
    std::printf("run (two spots, lockstep): %.1f s wall; hfv-report: %.2f s; run folder %s\n",
                std::chrono::duration<double>(ran - start).count(),
                std::chrono::duration<double>(reported - ran).count(), g_run.c_str());
  }
};

TEST_F(Report, PlotsHoldEveryRecordedSample) {
  ASSERT_TRUE(Exists(g_run + "/report.html"));
  const auto rec = LoadRecording(g_run + "/run.mcap");
  const std::string data = g_run + "/report/data/";
  auto count = [&](const char* topic) { return rec.count(topic) ? rec.at(topic).size() : size_t{0}; };

  // Spot segments from the task state, as report.hpp defines them.
  std::vector<std::pair<uint64_t, int>> starts;
  std::vector<int> spots;
  {
    std::vector<std::pair<uint64_t, int>> task;
    for (const auto& m : rec.at("hfv/task_state")) {
      task.push_back({static_cast<uint64_t>(m.Get("header.tick")), static_cast<int>(m.Get("current_spot"))});
    }
    std::stable_sort(task.begin(), task.end(), [](auto& a, auto& b) { return a.first < b.first; });
    int cur = -1;
    for (const auto& [tick, spot] : task) {
      if (spot >= 0 && spot != cur) {
        cur = spot;
        starts.push_back({tick, spot});
        if (std::find(spots.begin(), spots.end(), spot) == spots.end()) spots.push_back(spot);
      }
    }
  }
  ASSERT_EQ(spots.size(), 2u) << "the two-spot scene names two spots";
  auto spot_of = [&](uint64_t tick) {
    int s = starts.front().second;
    for (const auto& [from, sp] : starts) {
      if (from > tick) break;
      s = sp;
    }
    return s;
  };

  size_t feature_rows = 0;
  for (int spot : spots) {
    size_t nf = 0, nt = 0;
    for (const auto& m : rec.at("hfv/features")) nf += spot_of(static_cast<uint64_t>(m.Get("header.tick"))) == spot;
    for (const auto& m : rec.at("hfv/spot_targets")) nt += spot_of(static_cast<uint64_t>(m.Get("header.tick"))) == spot;
    const std::string name = "features_spot" + std::to_string(spot);
    EXPECT_GT(nf, 30u) << name;
    EXPECT_EQ(CsvRows(data + name + ".csv").size(), nf) << name;
    EXPECT_EQ(CsvRows(data + "targets_spot" + std::to_string(spot) + ".csv").size(), nt) << name;
    EXPECT_EQ(Counts(data + name + ".count"), (std::vector<int64_t>{int64_t(nf), int64_t(nt)})) << name;
    feature_rows += CsvRows(data + name + ".csv").size();
    std::printf("spot %d: %zu feature samples, %zu target samples\n", spot, nf, nt);
  }
  EXPECT_EQ(feature_rows, count("hfv/features")) << "every feature sample in exactly one spot plot";

  const struct {
    const char* plot;
    std::vector<std::pair<const char*, const char*>> series;  // csv, topic
  } plots[] = {
      {"force", {{"force_truth", "hfv/ground_truth"}, {"force_filtered", "PSM1/body/measured_cf"}}},
      {"servo_error", {{"servo_error", "hfv/control_status"}}},
      {"joints", {{"joints", "PSM1/measured_js"}}},
      {"ecm", {{"ecm_joints", "ECM/measured_js"}, {"camera_pose", "ECM/measured_cp"}}},
  };
  for (const auto& p : plots) {
    std::vector<int64_t> expected;
    for (const auto& [csv, topic] : p.series) {
      EXPECT_GT(count(topic), 100u) << topic;
      EXPECT_EQ(CsvRows(data + csv + ".csv").size(), count(topic)) << csv;
      expected.push_back(static_cast<int64_t>(count(topic)));
      std::printf("%s: %s %zu samples\n", p.plot, topic, count(topic));
    }
    EXPECT_EQ(Counts(data + std::string(p.plot) + ".count"), expected) << p.plot << ": records gnuplot read";
  }

  // The plotted true force is the recorded one, sample for sample.
  const auto truth_rows = CsvRows(data + "force_truth.csv");
  const auto& truth = rec.at("hfv/ground_truth");
  ASSERT_EQ(truth_rows.size(), truth.size());
  double peak = 0.0;
  for (size_t i = 0; i < truth.size(); ++i) {
    ASSERT_EQ(truth_rows[i][0], truth[i].Get("header.tick")) << "row " << i;
    ASSERT_NEAR(truth_rows[i][2], truth[i].Get("normal_force_n"), 1e-9 + 1e-8 * std::fabs(truth_rows[i][2])) << "row " << i;
    peak = std::max(peak, truth[i].Get("peak_normal_force_n"));
  }
  EXPECT_GT(peak, 0.1) << "the run touched the skin";

  // The endoscope: the joints are the recorded ones; the camera pose is the recorded X_EC put in W by the run's
  // ecm.x_we (X_WC = X_WE X_EC), its view axis z_C; the page says the ECM never moved exactly when the recorded
  // joints and poses never changed.
  const std::string html = Slurp(g_run + "/report.html");
  {
    const hfv::model::Scene scene = hfv::model::LoadScene(g_run + "/config.pbtxt");
    const auto& js = rec.at("ECM/measured_js");
    const auto js_rows = CsvRows(data + "ecm_joints.csv");
    ASSERT_EQ(js_rows.size(), js.size());
    bool moved = false;
    for (size_t n = 0; n < js.size(); ++n) {
      for (int i = 0; i < 4; ++i) {
        const std::string f = "position[" + std::to_string(i) + "]";
        ASSERT_NEAR(js_rows[n][2 + i], js[n].Get(f), 1e-9 * (1 + std::fabs(js[n].Get(f)))) << "row " << n;
        moved = moved || js[n].Get(f) != js[0].Get(f);
      }
    }
    const auto& cp = rec.at("ECM/measured_cp");
    const auto cp_rows = CsvRows(data + "camera_pose.csv");
    ASSERT_EQ(cp_rows.size(), cp.size());
    double worst_p = 0.0, worst_d = 0.0;
    for (size_t n = 0; n < cp.size(); ++n) {
      double p[3], q[4];
      for (int i = 0; i < 3; ++i) p[i] = cp[n].Get("position_m[" + std::to_string(i) + "]");
      for (int i = 0; i < 4; ++i) q[i] = cp[n].Get("orientation_xyzw[" + std::to_string(i) + "]");
      const hfv::frames::Pose X_WC = scene.X_WE * hfv::frames::FromPositionQuaternion(p, q);
      for (int i = 0; i < 3; ++i) {
        worst_p = std::max(worst_p, std::fabs(cp_rows[n][2 + i] - 1e3 * X_WC.translation()[i]));
        worst_d = std::max(worst_d, std::fabs(cp_rows[n][5 + i] - X_WC.linear()(i, 2)));
      }
      // elevation of the view axis [deg]
      worst_d = std::max(worst_d, std::fabs(cp_rows[n][12] - std::asin(X_WC.linear()(2, 2)) * 180.0 / M_PI) / 1e3);
      for (int i = 0; i < 3; ++i) moved = moved || p[i] != cp[0].Get("position_m[" + std::to_string(i) + "]");
    }
    EXPECT_LT(worst_p, 1e-6) << "camera position [mm] in W";
    EXPECT_LT(worst_d, 1e-9) << "view axis in W, its elevation";
    if (!moved) {
      // Held: the recorded camera is the config's, X_WE X_EC0.
      EXPECT_LT(std::fabs(cp_rows[0][2] - 1e3 * scene.X_WC.translation().x()) +
                    std::fabs(cp_rows[0][3] - 1e3 * scene.X_WC.translation().y()) +
                    std::fabs(cp_rows[0][4] - 1e3 * scene.X_WC.translation().z()),
                1e-6);
    }
    EXPECT_EQ(html.find("The ECM never moved") != std::string::npos, !moved) << "moved " << moved;
    EXPECT_EQ(html.find("The ECM moved") != std::string::npos, moved) << "moved " << moved;
    std::printf("ecm: %zu joint samples, %zu poses, %s\n", js.size(), cp.size(), moved ? "moved" : "never moved");
  }

  // Figures exist, are referenced by the page, and one PNG per recorded camera frame.
  std::vector<std::string> figures = {"force.png", "servo_error.png", "joints.png", "ecm.png"};
  for (int spot : spots) figures.push_back("features_spot" + std::to_string(spot) + ".svg");
  const auto& images = rec.at("ECM/image_raw");
  EXPECT_GE(images.size(), 2u + 2 * spots.size()) << "frames at ticks 0 and 300, at touchdown and done per spot";
  // The event frames: per spot one during its dwell (touchdown) and one with the spot marked done.
  for (int spot : spots) {
    bool touchdown = false, done = false;
    for (const auto& im : images) {
      const auto tick = static_cast<uint64_t>(im.Get("header.tick"));
      const Decoded* task = nullptr;
      for (const auto& t : rec.at("hfv/task_state")) {
        if (static_cast<uint64_t>(t.Get("header.tick")) <= tick) task = &t;
      }
      if (task == nullptr) continue;
      touchdown = touchdown || (task->Get("phase") == 4 && task->Get("current_spot") == spot);  // PHASE_CONTACT_DWELL
      done = done || task->Get("spots[" + std::to_string(spot) + "]") == 2;                       // SPOT_DONE
    }
    EXPECT_TRUE(touchdown) << "no frame of spot " << spot << "'s touchdown";
    EXPECT_TRUE(done) << "no frame with spot " << spot << " done";
  }
  for (const auto& im : images) {
    const std::string file = "snapshot_tick" + std::to_string(static_cast<uint64_t>(im.Get("header.tick"))) + ".png";
    figures.push_back(file);
    const cv::Mat png = cv::imread(g_run + "/report/" + file);
    ASSERT_FALSE(png.empty()) << file;
    EXPECT_EQ(png.cols, static_cast<int>(im.Get("width"))) << file;
    EXPECT_EQ(png.rows, static_cast<int>(im.Get("height"))) << file;
  }
  for (const auto& f : figures) {
    struct stat st {};
    EXPECT_TRUE(stat((g_run + "/report/" + f).c_str(), &st) == 0 && st.st_size > 1000) << f;
    EXPECT_NE(html.find("src='report/" + f + "'"), std::string::npos) << f << " not on the page";
  }
  EXPECT_NE(html.find("<table class='summary'>"), std::string::npos) << "summary table";
}

TEST_F(Report, RendersInHeadlessChromium) {
  ASSERT_TRUE(Exists(g_chromium)) << g_chromium << " missing: deploy/setup installs Debian's chromium";
  mkdir(g_out_dir.c_str(), 0755);
  const std::string shot = g_out_dir + "/report.png", log = g_run + "/logs/chromium.log";
  std::remove(shot.c_str());
  char profile[] = "/tmp/hfv_report_chromium_XXXXXX";
  ASSERT_NE(mkdtemp(profile), nullptr);
  const auto start = std::chrono::steady_clock::now();
  ChildProcess chromium({g_chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                         "--disable-background-networking", "--disable-component-update", "--disable-sync",
                         std::string("--user-data-dir=") + profile, "--screenshot=" + shot, "--window-size=1280,2000",
                         "--enable-logging=stderr", "--v=0", "file://" + g_run + "/report.html"},
                        log);
  const int rc = chromium.Wait(150000ms);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  chromium.Kill();
  std::filesystem::remove_all(profile);  // the fresh profile is only for this run
  ASSERT_EQ(rc, 0) << "chromium (-1: timed out)\n" << Slurp(log);
  std::printf("chromium: %.1f s\n", wall_s);

  // Console: only the page's own check, and it found every figure.
  const size_t images = [&] {
    const std::string html = Slurp(g_run + "/report.html");
    size_t n = 0;
    for (size_t p = html.find("<img "); p != std::string::npos; p = html.find("<img ", p + 1)) ++n;
    return n;
  }();
  ASSERT_GT(images, 5u);
  const std::string expected = "hfv-report render-check: figures loaded " + std::to_string(images) + " of " +
                               std::to_string(images);
  std::istringstream in(Slurp(log));
  std::string line;
  bool checked = false;
  while (std::getline(in, line)) {
    // Chromium's own pages (chrome://) log too; only the report's messages count.
    if (line.find(":CONSOLE") == std::string::npos || line.find("source: file://") == std::string::npos) continue;
    if (line.find(expected) != std::string::npos) {
      checked = true;
    } else {
      ADD_FAILURE() << "console: " << line;
    }
  }
  EXPECT_TRUE(checked) << "no '" << expected << "' on the console:\n" << Slurp(log);

  const cv::Mat png = cv::imread(shot);
  ASSERT_FALSE(png.empty()) << shot << " missing";
  EXPECT_EQ(png.cols, 1280);
  EXPECT_EQ(png.rows, 2000);
  cv::Mat grey;
  cv::cvtColor(png, grey, cv::COLOR_BGR2GRAY);
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey, mean, stddev);
  const double non_white = 1.0 - cv::countNonZero(grey > 245) / static_cast<double>(grey.total());
  std::printf("screenshot %s: grey mean %.1f, stddev %.1f, %.1f %% not white\n", shot.c_str(), mean[0], stddev[0],
              100.0 * non_white);
  EXPECT_GT(stddev[0], 15.0) << "blank screenshot";
  EXPECT_GT(non_white, 0.03) << "blank screenshot";
}


// A moving endoscope: the test commands ECM/servo_jp each tick as hfv-ecm would (yaw +2 mrad and pitch -1 mrad a
// tick for 60 ticks, then held; well under the caps), in a short run of the same loop (domain + 1). The page says
// the ECM moved; the plotted joints are the recorded ones and follow the commands; the plotted camera position
// is X_WE FK(joints), computed here from the recorded joints through the ECM chain (not from ECM/measured_cp).
TEST(ReportEcm, AMovingEndoscopeIsDrawnAndSaidToMove) {
  const std::string run = hfv::testing::FreshDir("/tmp/hfv_report_test_ecm_" + std::to_string(getpid()));
  mkdir((run + "/logs").c_str(), 0755);
  {
    ChildProcess merge({g_bin + "/config_tool/hfv-config", "merge", "--base", "configs/default.pbtxt", "--overlay",
                        "configs/scenarios/two_spots.pbtxt", "--out", run + "/config.pbtxt"},
                       run + "/logs/merge.log");
    ASSERT_EQ(merge.Wait(20000ms), 0) << Slurp(run + "/logs/merge.log");
  }
  const hfv::model::Scene scene = hfv::model::LoadScene(run + "/config.pbtxt");
  const int domain = g_domain + 1;
  hfv::dds::ParticipantOptions o;
  o.domain_id = domain;
  o.clock_mode = "lockstep";
  o.name = "report_test_ecm";
  hfv::dds::Participant participant(o);
  hfv::dds::Writer<hfv::msg::JointCommandPubSubType> command(participant, hfv::dds::topics::kEcmServoJp);
  hfv::dds::Reader<hfv::msg::JointStatePubSubType> ecm_js(participant, hfv::dds::topics::kEcmMeasuredJs, 4096);
  constexpr int kMoveTicks = 60;
  constexpr double kYawStep = 0.002, kPitchStep = -0.001;
  uint64_t commanded = 0;
  // The sim's start gate waits for this commander (its heartbeat ACTIVE once its endpoints matched), so a slow
  // discovery on a loaded machine cannot leave the short run without it.
  hfv::service::HeartbeatPublisher heartbeat(participant, "ecmtest");
  const LoopRun r = RunLoop(run, domain, {}, {"--max-sim-time", "4"}, [&] {
    const bool ready = command.counters().matched >= 1 && ecm_js.counters().matched >= 1;
    heartbeat.Publish(0, 0, ready ? hfv::msg::SERVICE_ACTIVE : hfv::msg::SERVICE_STARTING, 0, 0, 0, 0, 0);
    hfv::msg::JointState js;
    if (!ecm_js.PopWait(js, 100ms)) return;
    const uint64_t n = js.header().tick();
    hfv::msg::JointCommand c;
    hfv::dds::Stamp(c, n, 0, "");
    const double k = static_cast<double>(std::min<uint64_t>(n + 1, kMoveTicks));
    for (int i = 0; i < 4; ++i) c.position()[i] = scene.q_ecm[i];
    c.position()[0] += kYawStep * k;
    c.position()[1] += kPitchStep * k;
    c.hold(false);
    if (command.Write(c)) ++commanded;
  }, ",ecmtest");
  ASSERT_TRUE(r.evaluate == 0 || r.evaluate == 3) << r.evaluate << "\n" << Slurp(run + "/logs/evaluate.log");
  ASSERT_EQ(r.record, 0) << Slurp(run + "/logs/record.log");
  ChildProcess report({g_bin + "/report/hfv-report", run}, run + "/logs/report.log");
  ASSERT_EQ(report.Wait(180000ms), 0) << Slurp(run + "/logs/report.log");
  EXPECT_GT(commanded, static_cast<uint64_t>(kMoveTicks));

  const std::string html = Slurp(run + "/report.html");
  EXPECT_NE(html.find("The ECM moved"), std::string::npos);
  EXPECT_EQ(html.find("The ECM never moved"), std::string::npos);
  const auto js = CsvRows(run + "/report/data/ecm_joints.csv");
  const auto cp = CsvRows(run + "/report/data/camera_pose.csv");
  ASSERT_GT(js.size(), static_cast<size_t>(kMoveTicks) + 10);
  ASSERT_EQ(cp.size(), js.size());
  hfv::kinematics::ChainData data(scene.ecm);
  double worst_p = 0.0, yaw_moved = 0.0, pitch_moved = 0.0, turned = 0.0;
  for (size_t n = 0; n < js.size(); ++n) {
    ASSERT_EQ(cp[n][0], js[n][0]) << "row " << n << ": the same tick";
    Eigen::VectorXd q(4);
    for (int i = 0; i < 4; ++i) q[i] = js[n][2 + i];
    ASSERT_EQ(hfv::kinematics::ForwardKinematics(scene.ecm, q, data), hfv::kinematics::KinematicsStatus::kOk);
    const hfv::frames::Vec3 p_mm = 1e3 * (scene.X_WE * data.X_BT).translation();
    for (int i = 0; i < 3; ++i) worst_p = std::max(worst_p, std::fabs(cp[n][2 + i] - p_mm[i]));
    yaw_moved = std::max(yaw_moved, js[n][2] - scene.q_ecm[0]);
    pitch_moved = std::min(pitch_moved, js[n][3] - scene.q_ecm[1]);
    turned = std::max(turned, cp[n][8]);
  }
  EXPECT_LT(worst_p, 1e-6) << "camera position [mm] against X_WE FK(recorded joints)";
  EXPECT_NEAR(yaw_moved, kYawStep * kMoveTicks, 1e-9);
  EXPECT_NEAR(pitch_moved, kPitchStep * kMoveTicks, 1e-9);
  EXPECT_GT(turned, 3.0) << "the view axis turned [deg]";
  std::printf("ecm sweep: %zu samples, %lu commands, yaw +%.4f rad, pitch %.4f rad, view axis turned %.2f deg; %s\n",
              js.size(), static_cast<unsigned long>(commanded), yaw_moved, pitch_moved, turned, run.c_str());
}
}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain,
                                   {{"--bin", &g_bin}, {"--out-dir", &g_out_dir}, {"--chromium", &g_chromium, false}},
                                   "report_test --domain N --bin BUILD/services --out-dir DIR [--chromium PATH]")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
