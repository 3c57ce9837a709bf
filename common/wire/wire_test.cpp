// The IDL compiled into the tools (idl/hfv.idl) decodes exactly what the generated PubSubTypes serialise:
// for every wire type the header fields come back, the decoder consumes the payload to its last byte (one
// byte less fails), and selected fields of several types (arrays, nested arrays, booleans, char strings)
// carry their values. The topic table names only wire types.
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <fastdds/rtps/common/SerializedPayload.h>

#include <map>

#include "dds/header.hpp"
#include "mcap/omgidl.hpp"
#include "wire/wire.hpp"

namespace {

namespace msg = hfv::msg;

template <class PST>
std::vector<uint8_t> Serialize(typename PST::type& m) {
  PST type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&m)());
  EXPECT_TRUE(type.serialize(&m, &payload));
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

std::map<std::string, hfv::mcap::CdrField> Decode(const std::string& type, const std::vector<uint8_t>& cdr) {
  static const hfv::mcap::IdlModel model(hfv::wire::WireIdl());
  std::map<std::string, hfv::mcap::CdrField> out;
  for (auto& f : hfv::mcap::DecodeCdr(model, type, cdr.data(), cdr.size())) out[f.path] = f;
  return out;
}

template <class PST>
class WireTypeTest : public ::testing::Test {};

using WireTypes = ::testing::Types<msg::ClockPubSubType, msg::JointStatePubSubType, msg::JointCommandPubSubType,
                                   msg::CartesianPosePubSubType, msg::RawWrenchPubSubType,
                                   msg::FilteredWrenchPubSubType, msg::CameraImagePubSubType,
                                   msg::FeaturesPubSubType, msg::SpotTargetsPubSubType,
                                   msg::ControlStatusPubSubType, msg::IkStatusPubSubType, msg::DirectivePubSubType,
                                   msg::TaskStatePubSubType, msg::LandmarkColoursPubSubType,
                                   msg::GroundTruthPubSubType, msg::SimStatusPubSubType, msg::HeartbeatPubSubType,
                                   msg::ForceTarePubSubType, msg::OperatorCommandPubSubType>;
TYPED_TEST_SUITE(WireTypeTest, WireTypes);

TYPED_TEST(WireTypeTest, HeaderRoundTripsAndThePayloadIsConsumedExactly) {
  using PST = TypeParam;
  auto m = std::make_unique<typename PST::type>();
  hfv::dds::Stamp(*m, 123456789012ull, -42, "RCM");
  m->header().seq(77);
  const std::string type = PST().getName();
  EXPECT_TRUE(hfv::wire::IsWireType(type)) << type;
  const auto cdr = Serialize<PST>(*m);
  const auto f = Decode(type, cdr);
  EXPECT_EQ(f.at("header.tick").text, "123456789012");
  EXPECT_EQ(f.at("header.stamp_ns").text, "-42");
  EXPECT_EQ(f.at("header.seq").text, "77");
  EXPECT_EQ(f.at("header.frame_id").text, "RCM");
  const std::vector<uint8_t> short_by_one(cdr.begin(), cdr.end() - 1);
  EXPECT_THROW(Decode(type, short_by_one), hfv::mcap::IdlError) << type << ": the decoder stops before the end";
}

TEST(Wire, FieldValuesOfArraysNestedArraysBooleansAndStrings) {
  msg::JointState js;
  for (int i = 0; i < 7; ++i) js.position()[i] = 0.1 * i - 0.25;
  js.effort()[6] = 1e-300;
  auto f = Decode("hfv::msg::JointState", Serialize<msg::JointStatePubSubType>(js));
  EXPECT_EQ(f.at("position[3]").number, js.position()[3]);
  EXPECT_EQ(f.at("position[0]").number, -0.25);
  EXPECT_EQ(f.at("effort[6]").number, 1e-300);

  msg::RawWrench w;
  w.count(33);
  w.samples()[5].torque_nm()[2] = -3.5;
  w.samples()[63].force_n()[0] = 9.25;
  f = Decode("hfv::msg::RawWrench", Serialize<msg::RawWrenchPubSubType>(w));
  EXPECT_EQ(f.at("count").text, "33");
  EXPECT_EQ(f.at("samples[5].torque_nm[2]").number, -3.5);
  EXPECT_EQ(f.at("samples[63].force_n[0]").number, 9.25);

  msg::JointCommand c;
  c.hold(true);
  f = Decode("hfv::msg::JointCommand", Serialize<msg::JointCommandPubSubType>(c));
  EXPECT_EQ(f.at("hold").text, "true");

  msg::Heartbeat hb;
  hfv::dds::SetFixedString(hb.service(), "controller");
  hb.pid(-5);
  hb.deadline_misses(18446744073709551615ull);
  f = Decode("hfv::msg::Heartbeat", Serialize<msg::HeartbeatPubSubType>(hb));
  EXPECT_EQ(f.at("service").text, "controller");
  EXPECT_EQ(f.at("pid").text, "-5");
  EXPECT_EQ(f.at("deadline_misses").text, "18446744073709551615");

  msg::ControlStatus cs;
  cs.target_spot(-1);
  cs.force_n(0.5);
  cs.hold_reason(msg::HOLD_FORCE_LIMIT);
  f = Decode("hfv::msg::ControlStatus", Serialize<msg::ControlStatusPubSubType>(cs));
  EXPECT_EQ(f.at("target_spot").text, "-1");
  EXPECT_EQ(f.at("force_n").number, 0.5);
  EXPECT_EQ(f.at("hold_reason").number, msg::HOLD_FORCE_LIMIT);

  auto image = std::make_unique<msg::CameraImage>();
  image->width(640);
  f = Decode("hfv::msg::CameraImage", Serialize<msg::CameraImagePubSubType>(*image));
  EXPECT_EQ(f.at("width").text, "640");
  EXPECT_EQ(f.at("data").text, "<921600 octets>");
}

TEST(Wire, TheTopicTableCoversTopicsHppWithWireTypes) {
  const auto& all = hfv::wire::AllTopics();
  EXPECT_EQ(all.size(), 25u);
  for (const auto& t : all) EXPECT_TRUE(hfv::wire::IsWireType(t.type_name)) << t.topic;
  ASSERT_NE(hfv::wire::FindTopic("PSM1/measured_js"), nullptr);
  EXPECT_EQ(hfv::wire::FindTopic("PSM1/measured_js")->type_name, "hfv::msg::JointState");
  EXPECT_EQ(hfv::wire::FindTopic("nope"), nullptr);
  EXPECT_FALSE(hfv::wire::IsWireType("hfv::msg::Nope"));
}

}  // namespace
