// A malformed sample on a subscribed topic is caught and counted, and the reader keeps working
// (MISSION §8: fastddsgen 2.3's deserialisers catch only NotEnoughMemoryException, so a bad boolean throws
// eprosima::fastcdr::exception::BadParamException out of take_next_sample()).
// The garbage comes from a raw writer that registers a type of the same name with its own serialiser.
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastrtps/rtps/common/SerializedPayload.h>
#include <gtest/gtest.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <cstring>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"

namespace {

using namespace std::chrono_literals;
int g_domain = 12;

// Writes a JointCommand-shaped payload whose `hold` boolean byte is 7 (CDR allows only 0 or 1).
class GarbageJointCommandType : public eprosima::fastdds::dds::TopicDataType {
 public:
  GarbageJointCommandType() {
    setName(hfv::msg::JointCommandPubSubType().getName());
    m_typeSize = hfv::msg::JointCommandPubSubType().m_typeSize;
    m_isGetKeyDefined = false;
  }
  bool serialize(void*, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override {
    // encapsulation CDR little endian, then header (40 bytes), 7 doubles (56 bytes), then the bad bool.
    const uint32_t body = 40 + 56 + 1;
    std::memset(payload->data, 0, 4 + body);
    payload->data[1] = 0x01;
    payload->data[4 + 96] = 7;
    payload->length = 4 + body;
    payload->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t*, void*) override { return false; }
  std::function<uint32_t()> getSerializedSizeProvider(void*) override {
    return [] { return 4u + 40u + 56u + 1u; };
  }
  void* createData() override { return new hfv::msg::JointCommand(); }
  void deleteData(void* data) override { delete static_cast<hfv::msg::JointCommand*>(data); }
  bool getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) override { return false; }
};

TEST(DdsMalformed, BadCdrIsCountedAndTheReaderSurvives) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.name = "hfv-test-reader";
  hfv::dds::Participant reader_participant(o);
  hfv::dds::Reader<hfv::msg::JointCommandPubSubType> reader(reader_participant, "test/cmd", "lockstep.command");

  o.name = "hfv-test-garbage";
  hfv::dds::Participant garbage_participant(o);
  auto* topic = garbage_participant.GetTopic("test/cmd", eprosima::fastdds::dds::TypeSupport(new GarbageJointCommandType()));
  auto* garbage = garbage_participant.publisher()->create_datawriter_with_profile(topic, "lockstep.command");
  ASSERT_NE(garbage, nullptr);

  o.name = "hfv-test-good";
  hfv::dds::Participant good_participant(o);
  hfv::dds::Writer<hfv::msg::JointCommandPubSubType> good(good_participant, "test/cmd", "lockstep.command");
  ASSERT_TRUE(good.WaitForMatched(1, 20s));
  ASSERT_TRUE(reader.WaitForMatched(2, 20s));

  hfv::msg::JointCommand dummy;
  // Resend until the reader has seen at least one garbage sample (discovery is asymmetric).
  for (int i = 0; i < 100 && reader.BadSamples() == 0; ++i) {
    ASSERT_TRUE(garbage->write(&dummy));
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_GE(reader.BadSamples(), 1u) << "malformed samples were not counted";
  EXPECT_EQ(reader.Queued(), 0u) << "a malformed sample was queued";

  // The same reader still delivers valid samples.
  hfv::msg::JointCommand cmd;
  cmd.position()[2] = 0.12;
  hfv::msg::JointCommand got;
  bool received = false;
  for (int i = 0; i < 100 && !received; ++i) {
    ASSERT_TRUE(good.Write(cmd));
    received = reader.PopWait(got, 100ms);
  }
  ASSERT_TRUE(received) << "the reader stopped delivering after a malformed sample";
  EXPECT_EQ(got.position()[2], 0.12);
  std::cout << "bad samples counted: " << reader.BadSamples()
            << ", valid received: " << reader.counters().samples.load() << "\n";
  garbage_participant.publisher()->delete_datawriter(garbage);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--domain") == 0) g_domain = std::atoi(argv[i + 1]);
  }
  return RUN_ALL_TESTS();
}
