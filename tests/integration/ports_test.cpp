// The topic table and a service's declared ports, on real participants (label `integration`, inside
// `unshare -n` by netns_run.sh):
// 1. every topic's type name is the generated type's own (the table agrees with the IDL), names are unique;
// 2. a participant with declared topics creates the endpoints they list and refuses any other, by direction;
// 3. the ready checks of the declared ports follow matching, and a declared port without an endpoint is an error;
// 4. --help and --ports text come from the same declaration (heartbeat added once).
#include <gtest/gtest.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "service/ports.hpp"
#include "service/ready.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::service::DeclarePorts;
using hfv::service::Reads;
using hfv::service::ReadsOptional;
using hfv::service::Writes;

int g_domain = 25;

template <class PST>
void ExpectIdlName(const hfv::dds::Topic<PST>& t) {
  EXPECT_EQ(std::string(PST().getName()), t.type) << t.name;
  EXPECT_NE(hfv::dds::FindTopic(t.name), nullptr) << t.name;
}

TEST(TopicTable, TypeNamesAreTheGeneratedTypesAndNamesAreUnique) {
  ExpectIdlName(topics::kClock);
  ExpectIdlName(topics::kMeasuredJs);
  ExpectIdlName(topics::kJointStateTick);
  ExpectIdlName(topics::kMeasuredCp);
  ExpectIdlName(topics::kRawWrench);
  ExpectIdlName(topics::kImage);
  ExpectIdlName(topics::kGroundTruth);
  ExpectIdlName(topics::kSimStatus);
  ExpectIdlName(topics::kFeatures);
  ExpectIdlName(topics::kSpotTargets);
  ExpectIdlName(topics::kMeasuredCf);
  ExpectIdlName(topics::kForceTare);
  ExpectIdlName(topics::kServoCp);
  ExpectIdlName(topics::kControlStatus);
  ExpectIdlName(topics::kServoJp);
  ExpectIdlName(topics::kIkStatus);
  ExpectIdlName(topics::kDirective);
  ExpectIdlName(topics::kTaskState);
  ExpectIdlName(topics::kOperatingState);
  ExpectIdlName(topics::kLandmarkColours);
  ExpectIdlName(topics::kOperator);
  ExpectIdlName(topics::kHeartbeat);
  ExpectIdlName(topics::kEcmMeasuredJs);
  ExpectIdlName(topics::kEcmMeasuredCp);
  ExpectIdlName(topics::kEcmServoJp);
  std::set<std::string> names;
  for (const auto& t : hfv::dds::AllTopics()) EXPECT_TRUE(names.insert(t.name).second) << t.name;
  EXPECT_EQ(names.size(), 25u);
  EXPECT_EQ(hfv::dds::FindTopic("hfv/no_such_topic"), nullptr);
}

hfv::dds::ParticipantOptions Options(const std::string& name, const hfv::service::Ports& ports) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.name = name;
  o.declared = hfv::service::DeclaredTopicsOf(ports);
  return o;
}

const hfv::service::Ports& TestPorts() {
  static const hfv::service::Ports ports = DeclarePorts({
      Reads(topics::kMeasuredJs, "joints"),
      ReadsOptional(topics::kOperator),
      Writes(topics::kServoCp, "target"),
  });
  return ports;
}

TEST(DeclaredPorts, TheParticipantCreatesWhatIsDeclaredAndRefusesTheRest) {
  hfv::dds::Participant p(Options("ports-a", TestPorts()));
  hfv::dds::Reader<msg::JointStatePubSubType> js(p, topics::kMeasuredJs);
  hfv::dds::Writer<msg::CartesianPosePubSubType> target(p, topics::kServoCp);
  hfv::dds::Writer<msg::HeartbeatPubSubType> heartbeat(p, topics::kHeartbeat);
  // Undeclared topic; declared topic in the other direction.
  EXPECT_THROW(hfv::dds::Reader<msg::FeaturesPubSubType>(p, topics::kFeatures), hfv::dds::DdsError);
  EXPECT_THROW(hfv::dds::Writer<msg::JointStatePubSubType>(p, topics::kMeasuredJs), hfv::dds::DdsError);
  EXPECT_THROW(hfv::dds::Reader<msg::CartesianPosePubSubType>(p, topics::kServoCp), hfv::dds::DdsError);
  EXPECT_EQ(p.MatchedOn(topics::kMeasuredJs, false), 0);
  EXPECT_EQ(p.MatchedOn(topics::kMeasuredJs, true), -1);
  EXPECT_EQ(p.MatchedOn(topics::kFeatures, false), -1);  // the refused reader left no record
}

TEST(DeclaredPorts, AnUndeclaredParticipantIsNotChecked) {
  hfv::dds::Participant p(Options("ports-open", hfv::service::Ports{}));
  hfv::dds::Reader<msg::FeaturesPubSubType> features(p, topics::kFeatures);
  hfv::dds::Writer<msg::FeaturesPubSubType> writer(p, topics::kFeatures);
  EXPECT_EQ(p.MatchedOn(topics::kFeatures, false), writer.WaitForMatched(1, 10s) ? 1 : 0);
}

TEST(DeclaredPorts, ReadyChecksFollowMatchingAndNeedEveryReadyEndpoint) {
  hfv::dds::Participant p(Options("ports-b", TestPorts()));
  {
    hfv::dds::Reader<msg::JointStatePubSubType> js(p, topics::kMeasuredJs);
    // The ready writer on PSM1/servo_cp was never created.
    EXPECT_THROW(hfv::service::ReadyChecks(TestPorts(), p), std::logic_error);
  }
  hfv::dds::Reader<msg::JointStatePubSubType> js(p, topics::kMeasuredJs);
  hfv::dds::Writer<msg::CartesianPosePubSubType> target(p, topics::kServoCp);
  const auto checks = hfv::service::ReadyChecks(TestPorts(), p);
  ASSERT_EQ(checks.size(), 2u);  // the optional operator reader and heartbeat writer are not waited for
  EXPECT_EQ(checks[0].first, "a PSM1/measured_js writer");
  EXPECT_EQ(checks[1].first, "a PSM1/servo_cp reader");
  EXPECT_FALSE(checks[0].second());
  EXPECT_FALSE(checks[1].second());

  hfv::dds::Participant peer(Options("ports-peer", hfv::service::Ports{}));
  hfv::dds::Writer<msg::JointStatePubSubType> js_writer(peer, topics::kMeasuredJs);
  ASSERT_TRUE(js_writer.WaitForMatched(1, 10s));
  // The reader's side of the match may come a moment after the writer's.
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (!checks[0].second() && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(checks[0].second());
  EXPECT_FALSE(checks[1].second());
  hfv::dds::Reader<msg::CartesianPosePubSubType> target_reader(peer, topics::kServoCp);
  ASSERT_TRUE(target.WaitForMatched(1, 10s));
  EXPECT_TRUE(checks[1].second());
}

TEST(DeclaredPorts, HelpAndListingComeFromTheDeclaration) {
  const auto& ports = TestPorts();
  int heartbeats = 0;
  for (const auto& port : ports.ports) heartbeats += std::string(port.topic.name) == "hfv/heartbeat";
  EXPECT_EQ(heartbeats, 1);
  EXPECT_EQ(hfv::service::PortsListing(ports),
            "read PSM1/measured_js hfv::msg::JointState sensor\n"
            "read hfv/operator hfv::msg::OperatorCommand state\n"
            "write PSM1/servo_cp hfv::msg::CartesianPose command\n"
            "write hfv/heartbeat hfv::msg::Heartbeat status\n");
  EXPECT_EQ(hfv::service::PortsHelp(ports),
            "Reads:  PSM1/measured_js (JointState, sensor): joints\n"
            "        hfv/operator (OperatorCommand, state)\n"
            "Writes: PSM1/servo_cp (CartesianPose, command): target\n"
            "        hfv/heartbeat (Heartbeat, status)\n");
  EXPECT_EQ(hfv::service::PortsHelp(hfv::service::Ports{}), "");
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--domain") == 0 && i + 1 < argc) g_domain = std::atoi(argv[++i]);
  }
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
