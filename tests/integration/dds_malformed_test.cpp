// A malformed sample on a subscribed topic is caught and counted, and the reader keeps working
// (docs/METHOD.md §Network: fastddsgen 2.3's deserialisers catch only NotEnoughMemoryException, so a bad boolean throws
// eprosima::fastcdr::exception::BadParamException out of take_next_sample()).
// The garbage comes from a raw writer that registers a type of the same name with its own serialiser.
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastrtps/rtps/common/SerializedPayload.h>
#include <gtest/gtest.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <iostream>
#include <thread>
#include <cstring>
#include <memory>
#include <mutex>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "truncated_type.hpp"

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

// Truncated CameraImage payloads (4 + 8 bytes) after valid images, on the image reader of each kind, with
// hfv-camera's QoS (lockstep.sensor) and its validator (encoding, size, step). What does the handler get?
struct ImageRun {
  uint64_t bad = 0;                  // counted as bad by the reader
  std::vector<uint64_t> after_ticks;  // ticks of the samples handed on after the truncated ones were sent
  int valid_before = 0;
};

bool LooksLikeAnImage(const hfv::msg::CameraImage& m) {
  return m.encoding() == hfv::msg::ENCODING_RGB8 && m.width() == 640 && m.height() == 480 && m.step() == 1920;
}

template <template <class> class ReaderT>
ImageRun RunTruncatedImages(const std::string& topic) {
  using hfv::msg::CameraImage;
  using hfv::msg::CameraImagePubSubType;
  ImageRun run;
  std::mutex m;
  bool garbage_phase = false;
  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.name = "hfv-test-image-reader";
  hfv::dds::Participant reader_participant(o);
  ReaderT<CameraImagePubSubType> reader(
      reader_participant, topic, "lockstep.sensor",
      [&](const CameraImage& img, const hfv::dds::ReceiveInfo&) {
        std::lock_guard<std::mutex> lock(m);
        if (garbage_phase) {
          run.after_ticks.push_back(img.header().tick());
        } else {
          run.valid_before++;
        }
      },
      LooksLikeAnImage);

  o.name = "hfv-test-image-good";
  hfv::dds::Participant good_participant(o);
  hfv::dds::Writer<CameraImagePubSubType> good(good_participant, topic, "lockstep.sensor");
  o.name = "hfv-test-image-garbage";
  hfv::dds::Participant garbage_participant(o);
  auto* t = garbage_participant.GetTopic(
      topic, eprosima::fastdds::dds::TypeSupport(new hfv::testing::TruncatedSampleType<CameraImagePubSubType>()));
  auto* garbage = garbage_participant.publisher()->create_datawriter_with_profile(t, "lockstep.sensor");
  EXPECT_NE(garbage, nullptr);
  if (garbage == nullptr) return run;
  EXPECT_TRUE(good.WaitForMatched(1, 20s));
  EXPECT_TRUE(reader.WaitForMatched(2, 20s));
  eprosima::fastdds::dds::PublicationMatchedStatus st;
  for (int i = 0; i < 200; ++i) {
    garbage->get_publication_matched_status(st);
    if (st.current_count >= 1) break;
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_GE(st.current_count, 1);

  auto image = std::make_unique<CameraImage>();
  image->width(640);
  image->height(480);
  image->step(1920);
  image->encoding(hfv::msg::ENCODING_RGB8);
  for (uint64_t tick = 1; tick <= 8; ++tick) {
    image->header().tick(tick);
    image->header().stamp_ns(static_cast<int64_t>(tick) * 33000000);
    std::memset(image->data().data(), static_cast<int>(tick), image->data().size());
    EXPECT_TRUE(good.Write(*image));
    std::this_thread::sleep_for(20ms);
  }
  for (int i = 0; i < 100; ++i) {
    {
      std::lock_guard<std::mutex> lock(m);
      if (run.valid_before >= 8) break;
    }
    std::this_thread::sleep_for(50ms);
  }
  {
    std::lock_guard<std::mutex> lock(m);
    garbage_phase = true;
  }
  char dummy[8] = {};
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(garbage->write(dummy));
    std::this_thread::sleep_for(50ms);
  }
  // Every one of the 5 is either counted or handed on: wait for that, at most 5 s.
  for (int i = 0; i < 100; ++i) {
    std::lock_guard<std::mutex> lock(m);
    if (reader.BadSamples() + run.after_ticks.size() >= 5) break;
    std::this_thread::sleep_for(50ms);
  }
  std::this_thread::sleep_for(200ms);
  std::lock_guard<std::mutex> lock(m);
  run.bad = reader.BadSamples();
  garbage_participant.publisher()->delete_datawriter(garbage);
  return run;
}

std::string Ticks(const std::vector<uint64_t>& ticks) {
  std::string s;
  for (uint64_t t : ticks) s += " " + std::to_string(t);
  return s.empty() ? " none" : s;
}

// LoanReader, for the record (not asserted: it shows why hfv-camera no longer uses it): a truncated payload of a
// plain type is lent without deserialisation, so it is counted only when the pool buffer it lands in fails the
// validator, and otherwise handed on as a stale earlier image.
TEST(DdsMalformed, TruncatedImagesOnALoanReaderForTheRecord) {
  const ImageRun r = RunTruncatedImages<hfv::dds::LoanReader>("test/image_loan");
  std::cout << "LoanReader: " << r.valid_before << " valid images, then 5 truncated: " << r.bad
            << " counted as bad, " << r.after_ticks.size() << " handed on as images (ticks:" << Ticks(r.after_ticks)
            << ")\n";
  EXPECT_EQ(r.valid_before, 8);
}

// TakeReader (hfv-camera's image reader): every truncated image is deserialised, fails, is counted and dropped.
TEST(DdsMalformed, TruncatedImagesOnATakeReaderAreAllCountedAndNoneHandedOn) {
  const ImageRun r = RunTruncatedImages<hfv::dds::TakeReader>("test/image_take");
  std::cout << "TakeReader: " << r.valid_before << " valid images, then 5 truncated: " << r.bad
            << " counted as bad, " << r.after_ticks.size() << " handed on as images (ticks:" << Ticks(r.after_ticks)
            << ")\n";
  EXPECT_EQ(r.valid_before, 8);
  EXPECT_EQ(r.bad, 5u);
  EXPECT_TRUE(r.after_ticks.empty()) << "handed on after the truncated images: ticks" << Ticks(r.after_ticks);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--domain") == 0) g_domain = std::atoi(argv[i + 1]);
  }
  return RUN_ALL_TESTS();
}
