// The lockstep start gate's decision: which awaited services are still missing, and when a shared name is reported.
#include "service/start_gate.hpp"

#include <gtest/gtest.h>
#include <hfv/msg/hfv.h>

namespace hfv::service {
namespace {

TEST(MissingServices, NeverHeardAndStartingAreMissingInTheOrderAwaited) {
  const std::vector<std::string> awaited = {"ik", "camera", "force"};
  EXPECT_EQ(MissingServices(awaited, {}), "ik, camera, force");
  EXPECT_EQ(MissingServices(awaited, {{"camera", msg::SERVICE_STARTING}, {"force", msg::SERVICE_ACTIVE}}),
            "ik, camera");
  EXPECT_EQ(MissingServices(awaited, {{"ik", msg::SERVICE_ACTIVE},
                                      {"camera", msg::SERVICE_ACTIVE},
                                      {"force", msg::SERVICE_ACTIVE}}),
            "");
}

TEST(MissingServices, AnyStateButStartingCounts) {
  for (uint32_t state : {msg::SERVICE_ACTIVE, msg::SERVICE_HOLD, msg::SERVICE_FAULT, msg::SERVICE_STOPPING}) {
    EXPECT_EQ(MissingServices({"ik"}, {{"ik", state}}), "") << state;
  }
  EXPECT_EQ(MissingServices({}, {}), "");
}

TEST(MissingServices, ServicesNotAwaitedDoNotMatter) {
  EXPECT_EQ(MissingServices({"ik"}, {{"ik", msg::SERVICE_ACTIVE}, {"monitor", msg::SERVICE_STARTING}}), "");
}

TEST(StartGate, TheLastStateHeardDecides) {
  StartGate gate({"ik", "camera"});
  EXPECT_EQ(gate.Missing(), "ik, camera");
  gate.Hear("ik", msg::SERVICE_ACTIVE, 1);
  EXPECT_EQ(gate.Missing(), "camera");
  gate.Hear("camera", msg::SERVICE_STARTING, 2);
  EXPECT_EQ(gate.Missing(), "camera");
  gate.Hear("camera", msg::SERVICE_ACTIVE, 2);
  EXPECT_EQ(gate.Missing(), "");
  gate.Hear("ik", msg::SERVICE_STARTING, 1);  // back to STARTING: missing again
  EXPECT_EQ(gate.Missing(), "ik");
}

TEST(StartGate, AnAwaitedNameFromASecondWriterIsReportedOnceAndEitherOpensTheGate) {
  StartGate gate({"ik"});
  EXPECT_FALSE(gate.Hear("ik", msg::SERVICE_STARTING, 1));
  EXPECT_FALSE(gate.Hear("ik", msg::SERVICE_STARTING, 1));
  EXPECT_TRUE(gate.Hear("ik", msg::SERVICE_ACTIVE, 2));  // a second writer: reported
  EXPECT_EQ(gate.Missing(), "");
  EXPECT_FALSE(gate.Hear("ik", msg::SERVICE_STARTING, 3));  // reported once only
  EXPECT_FALSE(gate.Hear("ik", msg::SERVICE_ACTIVE, 2));
}

TEST(StartGate, ANameNotAwaitedIsNeverReported) {
  StartGate gate({"ik"});
  EXPECT_TRUE(gate.Awaits("ik"));
  EXPECT_FALSE(gate.Awaits("monitor"));
  EXPECT_FALSE(gate.Hear("monitor", msg::SERVICE_ACTIVE, 1));
  EXPECT_FALSE(gate.Hear("monitor", msg::SERVICE_ACTIVE, 2));
  EXPECT_EQ(gate.Missing(), "ik");
}

}  // namespace
}  // namespace hfv::service
