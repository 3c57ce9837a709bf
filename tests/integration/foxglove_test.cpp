// hfv-foxglove during a real lockstep run (netns, domain 190), seen by two independent clients:
// - Foxglove's own client library (tests/foxglove_js/client.mjs on @foxglove/ws-protocol) subscribes to every
//   channel while the closed loop runs; afterwards every hfv message it got is compared with the run's
//   recording (hfv-record, read with @mcap/core), decoded with the advertised schemas by
//   @foxglove/omgidl-serialization; the RawImage, SceneUpdate and FrameTransforms channels are checked against
//   the CDR frames, the true tool pose and the recorded landmark colours (client.mjs says what exactly);
// - a plain page in headless Chromium (tests/foxglove_js/view.html, driven by screenshot.mjs) opens the socket
//   and draws a live camera frame from foxglove/image; the screenshot is kept in foxglove_test_output/ and must
//   show the target (red), idle (yellow) and end-effector (blue) landmark colours over the skin.
// And the service's own contract: --help, a bad config and a bad flag, a taken port, SIGTERM ends it with 0.
// Skipped as a whole (exit 77, with the reason) when the npm packages of tests/foxglove_js are not installed.
// Usage: foxglove_test --domain N --bin BUILD/services --out-dir DIR [--chromium PATH] (ctest passes them).
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"

namespace {

using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

std::string g_bin, g_out_dir, g_chromium = "/usr/bin/chromium";
int g_domain = 190;
std::string g_run;
constexpr int kPort = 8765;  // the default, inside the test's own network namespace

bool PortOpen(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}

size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

bool WaitFor(const std::function<bool()>& ready, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (!ready()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(50ms);
  }
  return true;
}

struct RunResult {
  int sim = -1, record = -1, bridge = -1, collect = -1, screenshot = -1, compare = -1;
  std::string compare_out, screenshot_out, bridge_out;
  double wall_s = 0;
};
RunResult g_result;

class Foxglove : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    g_run = hfv::testing::FreshDir("/tmp/hfv_foxglove_test_" + std::to_string(getpid()));
    hfv::testing::FreshDir(g_out_dir);
    const std::string logs = g_run + "/", config = g_run + "/config.pbtxt";
    {
      ChildProcess merge({g_bin + "/config_tool/hfv-config", "merge", "--base", "configs/default.pbtxt", "--overlay",
                          "configs/scenarios/two_spots.pbtxt", "--out", config},
                         logs + "merge.log");
      ASSERT_EQ(merge.Wait(20000ms), 0) << ReadFile(logs + "merge.log");
    }
    auto args = [&](const std::string& service) {
      return std::vector<std::string>{g_bin + "/" + service + "/hfv-" + service, "--config", config, "--domain",
                                      std::to_string(g_domain), "--clock", "lockstep"};
    };
    const auto start = std::chrono::steady_clock::now();
    ChildProcess bridge(args("foxglove"), logs + "foxglove.log");
    ASSERT_TRUE(WaitFor([] { return PortOpen(kPort); }, 20000ms)) << ReadFile(logs + "foxglove.log");
    // The two clients connect before the run starts.
    const std::string js = "tests/foxglove_js/check.sh";
    ChildProcess collect({js, "client.mjs", "collect", "--url", "ws://127.0.0.1:" + std::to_string(kPort), "--out",
                          g_run + "/got.bin", "--until-tick", "700", "--seconds", "150"},
                         logs + "collect.log");
    // The page keeps the first frame stamped at or after 10 s of sim time: the first spot is the target (red)
    // from about 9 s (after the home move and its calibration tilts) until it is done at about 16 s, and frames
    // come 10 a wall-clock second (the rate the collecting client sets), so even a run at 20 times real time
    // gives one within that span.
    ChildProcess screenshot({js, "screenshot.mjs", "--chromium", g_chromium, "--url",
                             "ws://127.0.0.1:" + std::to_string(kPort), "--after-ns", "10000000000", "--out",
                             g_out_dir + "/foxglove_camera.png", "--timeout", "150"},
                            logs + "screenshot.log");
    ASSERT_TRUE(WaitFor([&] { return Count(ReadFile(logs + "foxglove.log"), " connected") >= 2; }, 60000ms))
        << ReadFile(logs + "foxglove.log") << ReadFile(logs + "collect.log") << ReadFile(logs + "screenshot.log");
    std::vector<std::unique_ptr<ChildProcess>> procs;
    auto sim = args("sim");
    sim.insert(sim.end(), {"--await", "camera,force,controller,ik,supervisor,record,foxglove", "--max-ticks", "760"});
    for (const char* s : {"camera", "force", "controller", "ik"}) {
      procs.push_back(std::make_unique<ChildProcess>(args(s), logs + s + ".log"));
    }
    auto sup = args("supervisor");
    sup.insert(sup.end(), {"--journal", g_run + "/journal"});
    procs.push_back(std::make_unique<ChildProcess>(sup, logs + "supervisor.log"));
    auto rec = args("record");
    rec.insert(rec.end(), {"--out", g_run + "/run.mcap", "--snapshot-ticks", "0"});
    ChildProcess record(rec, logs + "record.log");
    ChildProcess sim_process(sim, logs + "sim.log");
    g_result.sim = sim_process.Wait(150000ms);
    g_result.collect = collect.Wait(60000ms);
    g_result.screenshot = screenshot.Wait(60000ms);
    std::this_thread::sleep_for(300ms);
    g_result.record = record.Kill();  // SIGTERM: hfv-record writes the summary and closes the file
    for (auto& p : procs) p->Kill();
    g_result.bridge = bridge.Kill();
    g_result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    g_result.bridge_out = ReadFile(logs + "foxglove.log");
    g_result.screenshot_out = ReadFile(logs + "screenshot.log");
    ChildProcess compare({js, "client.mjs", "compare", "--in", g_run + "/got.bin", "--mcap", g_run + "/run.mcap"},
                         logs + "compare.log");
    g_result.compare = compare.Wait(60000ms);
    g_result.compare_out = ReadFile(logs + "compare.log");
    std::printf("[foxglove] run with both clients: %.1f s wall (sim %d, record %d, bridge %d, collect %d, shot %d)\n",
                g_result.wall_s, g_result.sim, g_result.record, g_result.bridge, g_result.collect,
                g_result.screenshot);
  }
};

TEST_F(Foxglove, TheRunAndTheBridgeEndCleanly) {
  EXPECT_EQ(g_result.sim, 0) << ReadFile(g_run + "/sim.log");
  EXPECT_EQ(g_result.record, 0) << ReadFile(g_run + "/record.log");
  EXPECT_EQ(g_result.bridge, 0) << g_result.bridge_out;  // SIGTERM is a clean stop
  EXPECT_NE(g_result.bridge_out.find("listening on ws://127.0.0.1:8765"), std::string::npos) << g_result.bridge_out;
  EXPECT_NE(g_result.bridge_out.find("PSM1/measured_js"), std::string::npos) << "the exit table names what was sent";
  EXPECT_EQ(g_result.collect, 0) << ReadFile(g_run + "/collect.log");
}

TEST_F(Foxglove, FoxgloveClientGetsEveryChannelAsRecorded) {
  std::printf("%s", g_result.compare_out.c_str());
  EXPECT_EQ(g_result.compare, 0) << g_result.compare_out;
  EXPECT_NE(g_result.compare_out.find(" 0 failed"), std::string::npos);
  // Every check of client.mjs ran (a check that was skipped would not count as passed).
  EXPECT_NE(g_result.compare_out.find("24 passed"), std::string::npos) << g_result.compare_out;
}

TEST_F(Foxglove, HeadlessChromiumDrawsALiveFrameWithTheLandmarkColours) {
  ASSERT_EQ(g_result.screenshot, 0) << g_result.screenshot_out;
  const std::string shot = g_out_dir + "/foxglove_camera.png";
  const cv::Mat bgr = cv::imread(shot, cv::IMREAD_COLOR);
  ASSERT_FALSE(bgr.empty()) << shot;
  ASSERT_EQ(bgr.cols, 640);
  ASSERT_EQ(bgr.rows, 480);
  // Landmark colours (configs/default.pbtxt): target red (255, 0, 0), idle yellow (255, 210, 0), end effector
  // blue (30, 80, 255), all shaded; the skin is (205, 150, 135) shaded.
  int red = 0, yellow = 0, blue = 0, skin = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(y, x);
      const double b = p[0], g = p[1], r = p[2];
      if (r > 120 && g < 0.3 * r && b < 0.3 * r) ++red;
      if (r > 120 && g > 0.65 * r && g < 0.95 * r && b < 0.3 * r) ++yellow;
      if (b > 120 && r < 0.5 * b && g < 0.7 * b) ++blue;
      if (r > 80 && g > 0.6 * r && g < 0.85 * r && b > 0.5 * r && b < 0.8 * r) ++skin;
    }
  }
  std::printf("[foxglove] screenshot %s: red %d, yellow %d, blue %d, skin %d pixels\n", shot.c_str(), red, yellow,
              blue, skin);
  EXPECT_GE(red, 40) << "the target quartet (4 spheres of about 6 px radius)";
  EXPECT_GE(yellow, 40) << "the idle quartets";
  EXPECT_GE(blue, 40) << "the end-effector quartet";
  EXPECT_GT(skin, 640 * 480 / 4) << "the skin fills the view";
}

TEST(FoxgloveService, HelpBadConfigBadFlagAndATakenPort) {
  const std::string bin = g_bin + "/foxglove/hfv-foxglove", log = g_run + "/contract.log";
  auto run = [&](const std::vector<std::string>& argv) {
    std::remove(log.c_str());
    ChildProcess p(argv, log);
    return p.Wait(20000ms);
  };
  EXPECT_EQ(run({bin, "--help"}), 0);
  EXPECT_NE(ReadFile(log).find("127.0.0.1:8765"), std::string::npos) << ReadFile(log);
  EXPECT_NE(ReadFile(log).find("foxglove.websocket.v1"), std::string::npos);
  EXPECT_EQ(run({bin, "--config", "/nonexistent/hfv.pbtxt"}), 1);
  EXPECT_NE(ReadFile(log).find("/nonexistent/hfv.pbtxt"), std::string::npos) << ReadFile(log);
  EXPECT_NE(run({bin, "--config", "configs/default.pbtxt", "--port", "70000"}), 0);
  EXPECT_NE(ReadFile(log).find("--port '70000'"), std::string::npos) << ReadFile(log);
  EXPECT_NE(run({bin, "--config", "configs/default.pbtxt", "--image-rate", "-1"}), 0);
  // A second bridge on a port that is taken says so and exits 1.
  ChildProcess first({bin, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain + 1), "--port",
                      "18766"},
                     g_run + "/first.log");
  ASSERT_TRUE(WaitFor([] { return PortOpen(18766); }, 20000ms)) << ReadFile(g_run + "/first.log");
  EXPECT_EQ(run({bin, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain + 2), "--port",
                 "18766"}),
            1);
  EXPECT_NE(ReadFile(log).find("cannot listen on 127.0.0.1:18766"), std::string::npos) << ReadFile(log);
  first.Signal(SIGINT);
  EXPECT_EQ(first.Wait(10000ms), 0) << ReadFile(g_run + "/first.log");
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain,
                                   {{"--bin", &g_bin}, {"--out-dir", &g_out_dir}, {"--chromium", &g_chromium, false}},
                                   "foxglove_test --domain N --bin BUILD/services --out-dir DIR [--chromium PATH]")) {
    return 2;
  }
  // Without Foxglove's client library (npm registry unreachable at setup) the whole test is skipped, saying why:
  // exit 77, ctest's SKIP_RETURN_CODE, which deploy/test lists at its end; never a pass.
  if (!std::filesystem::exists("tests/foxglove_js/node_modules/@foxglove/ws-protocol") ||
      std::system("command -v node > /dev/null 2>&1") != 0) {
    std::printf("foxglove_test: SKIPPED: node or tests/foxglove_js/node_modules is missing: run deploy/setup test "
                "where the npm registry is reachable (npm ci of the committed lockfile)\n");
    return 77;
  }
  return RUN_ALL_TESTS();
}
