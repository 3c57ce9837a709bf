#include "service/heartbeat_monitor.hpp"

#include <gtest/gtest.h>
#include <hfv/msg/hfv.h>

namespace hfv::service {
namespace {

using namespace std::chrono_literals;
using Clock = HeartbeatMonitor::Clock;

const Clock::time_point kT0 = Clock::time_point{} + 100s;

TEST(HeartbeatMonitor, AliveWhileEveryServiceBeatsWithinTheTimeout) {
  HeartbeatMonitor m({"sim", "ik"}, 1s, kT0);
  for (int i = 0; i < 20; ++i) {
    const auto t = kT0 + i * 250ms;
    m.Seen("sim", 10, msg::SERVICE_ACTIVE, t);
    m.Seen("ik", 11, msg::SERVICE_HOLD, t);  // holding is not missing
    EXPECT_EQ(m.Missing(t + 999ms), "") << i;
  }
  EXPECT_EQ(m.Count("sim"), 20u);
  EXPECT_EQ(m.Count("camera"), 0u);
}

TEST(HeartbeatMonitor, SilenceLongerThanTheTimeoutIsMissingAndSaysHowLong) {
  HeartbeatMonitor m({"sim", "ik"}, 1s, kT0);
  m.Seen("sim", 10, msg::SERVICE_ACTIVE, kT0 + 2s);
  m.Seen("ik", 11, msg::SERVICE_ACTIVE, kT0 + 1500ms);
  EXPECT_EQ(m.Missing(kT0 + 2500ms), "");
  std::string why;
  EXPECT_EQ(m.Missing(kT0 + 2600ms, &why), "ik");
  EXPECT_EQ(why, "no heartbeat for 1.10 s");
  // Back: a heartbeat from a new pid (a restart) counts as alive and as a restart.
  m.Seen("ik", 42, msg::SERVICE_STARTING, kT0 + 2700ms);
  m.Seen("sim", 10, msg::SERVICE_ACTIVE, kT0 + 2700ms);
  EXPECT_EQ(m.Missing(kT0 + 2800ms, &why), "");
  EXPECT_EQ(why, "");
  EXPECT_EQ(m.Restarts("ik"), 1u);
  EXPECT_EQ(m.Restarts("sim"), 0u);
}

TEST(HeartbeatMonitor, NeverHeardFromIsMissingOnlyAfterTheTimeoutFromStart) {
  HeartbeatMonitor m({"sim", "camera"}, 1s, kT0);
  m.Seen("sim", 10, msg::SERVICE_ACTIVE, kT0 + 900ms);
  EXPECT_EQ(m.Missing(kT0 + 1s), "");
  std::string why;
  EXPECT_EQ(m.Missing(kT0 + 1100ms, &why), "camera");
  EXPECT_EQ(why, "never heard from");
}

TEST(HeartbeatMonitor, FaultOrStoppingStateIsMissingAndOthersAreIgnored) {
  HeartbeatMonitor m({"force"}, 1s, kT0);
  std::string why;
  m.Seen("force", 5, msg::SERVICE_FAULT, kT0);
  EXPECT_EQ(m.Missing(kT0 + 10ms, &why), "force");
  EXPECT_EQ(why, "state FAULT");
  m.Seen("force", 5, msg::SERVICE_STOPPING, kT0 + 20ms);
  EXPECT_EQ(m.Missing(kT0 + 30ms, &why), "force");
  EXPECT_EQ(why, "state STOPPING");
  m.Seen("force", 5, msg::SERVICE_ACTIVE, kT0 + 40ms);
  m.Seen("monitor", 6, msg::SERVICE_FAULT, kT0 + 40ms);  // not critical
  EXPECT_EQ(m.Missing(kT0 + 50ms), "");
  // An older sample arriving late does not move the last-seen time back.
  m.Seen("force", 5, msg::SERVICE_ACTIVE, kT0 - 5s);
  EXPECT_EQ(m.Missing(kT0 + 1s), "");
}

TEST(HeartbeatMonitor, RejectsANonPositiveTimeout) {
  EXPECT_THROW(HeartbeatMonitor({"sim"}, 0s, kT0), std::invalid_argument);
}

}  // namespace
}  // namespace hfv::service
