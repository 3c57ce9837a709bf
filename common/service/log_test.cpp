// The one log line format of hfv services (common/service/log.hpp).
#include "service/log.hpp"

#include <gtest/gtest.h>

namespace hfv::service {
namespace {

TEST(LogLine, WallTimeSimTimeLevelProgramMessage) {
  // 2026-12-23T21:01:33.123Z
  const int64_t wall = 1798059693LL * 1000000000LL + 123456789LL;
  EXPECT_EQ(FormatLogLine(LogLevel::kInfo, wall, 12345678901LL, "hfv-supervisor", "phase SERVO -> HOLD"),
            "2026-12-23T21:01:33.123Z sim=12.345 INFO  hfv-supervisor: phase SERVO -> HOLD");
  EXPECT_EQ(FormatLogLine(LogLevel::kError, wall, -1, "hfv-sim", "bad config"),
            "2026-12-23T21:01:33.123Z sim=- ERROR hfv-sim: bad config");
  EXPECT_EQ(FormatLogLine(LogLevel::kWarn, wall, 0, "x", "a\nb"), "2026-12-23T21:01:33.123Z sim=0.000 WARN  x: a");
}

TEST(LogLine, EveryLevelHasAFiveCharacterName) {
  for (LogLevel l : {LogLevel::kDebug, LogLevel::kInfo, LogLevel::kWarn, LogLevel::kError}) {
    EXPECT_EQ(std::string(LogLevelName(l)).size(), 5u);
  }
}

TEST(LogLine, LogfTakesTheProgramFromTheOldPrefix) {
  ::testing::internal::CaptureStdout();
  SetLogSimTime(1500000000);
  Logf(LogLevel::kWarn, "hfv-ik: tick %d: hold\n", 7);
  SetLogSimTime(-1);
  Logf(LogLevel::kInfo, "no prefix here\nsecond line\n");
  const std::string out = ::testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find(" sim=1.500 WARN  hfv-ik: tick 7: hold\n"), std::string::npos) << out;
  EXPECT_NE(out.find(" sim=- INFO  hfv: no prefix here\n"), std::string::npos) << out;
  EXPECT_NE(out.find(" sim=- INFO  hfv: second line\n"), std::string::npos) << out;
}

}  // namespace
}  // namespace hfv::service
