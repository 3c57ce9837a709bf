// libFuzzer target "wire": the deserialisation of every type of idl/hfv.idl, as the services' readers run it.
//
// Input: byte 0 picks the type (modulo the number of types, in the order of kTypes below), the rest is the
// payload exactly as a DataReader hands it to its type support: 4-byte encapsulation header, then CDR.
// The payload goes through detail::GuardedType<PST>::deserialize, the function Fast DDS calls inside
// take_next_sample() for every hfv reader (dds::Deserialize: the generated code, every Fast CDR exception
// caught). Properties checked:
// - it never throws and never reads outside the payload (ASan), a failure is counted exactly once;
// - a payload that decodes is at least as long as the type's serialised size (all types are fixed-size);
// - the decoded message serialises, and that serialisation decodes and serialises to the same bytes;
// - hfv-monitor's generic decoder (mcap::DecodeCdr over the IDL text, the other consumer of wire bytes) reads
//   the re-serialised sample, and reads the same field values from the input as from the re-serialisation.
#include <fastdds/rtps/common/SerializedPayload.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "dds/participant.hpp"
#include "fuzz_check.hpp"
#include "mcap/omgidl.hpp"

namespace {

namespace msg = hfv::msg;
using eprosima::fastrtps::rtps::SerializedPayload_t;

const hfv::mcap::IdlModel& Idl() {
  static const hfv::mcap::IdlModel model([] {
    std::ifstream in(HFV_SOURCE_DIR "/idl/hfv.idl");
    HFV_FUZZ_CHECK(in.good());
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
  }());
  return model;
}

SerializedPayload_t Payload(const uint8_t* data, size_t size) {
  SerializedPayload_t payload(static_cast<uint32_t>(size));
  if (size > 0) std::memcpy(payload.data, data, size);
  payload.length = static_cast<uint32_t>(size);
  return payload;
}

bool SameFields(const std::vector<hfv::mcap::CdrField>& a, const std::vector<hfv::mcap::CdrField>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].path != b[i].path || a[i].text != b[i].text) return false;
  }
  return true;
}

template <class PST>
void FuzzType(const char* idl_name, const uint8_t* data, size_t size) {
  using Msg = typename PST::type;
  static std::atomic<uint64_t> failures{0};
  static hfv::dds::detail::GuardedType<PST> type(&failures);
  // Heap, once: CameraImage is 0.9 MB.
  static const std::unique_ptr<Msg> decoded = std::make_unique<Msg>();
  static const std::unique_ptr<Msg> again = std::make_unique<Msg>();

  SerializedPayload_t input = Payload(data, size);
  const uint64_t failures_before = failures.load();
  const bool ok = type.deserialize(&input, decoded.get());
  HFV_FUZZ_CHECK(failures.load() == failures_before + (ok ? 0 : 1));
  if (!ok) return;

  const uint32_t serialized_size = type.getSerializedSizeProvider(decoded.get())();
  HFV_FUZZ_CHECK(size >= serialized_size);

  SerializedPayload_t first(serialized_size);
  HFV_FUZZ_CHECK(type.serialize(decoded.get(), &first));
  HFV_FUZZ_CHECK(first.length == serialized_size);
  HFV_FUZZ_CHECK(type.deserialize(&first, again.get()));
  SerializedPayload_t second(serialized_size);
  HFV_FUZZ_CHECK(type.serialize(again.get(), &second));
  HFV_FUZZ_CHECK(second.length == first.length && std::memcmp(first.data, second.data, first.length) == 0);

  const auto reserialized = hfv::mcap::DecodeCdr(Idl(), idl_name, first.data, first.length);
  try {
    const auto from_input = hfv::mcap::DecodeCdr(Idl(), idl_name, data, size);
    HFV_FUZZ_CHECK(SameFields(from_input, reserialized));
  } catch (const hfv::mcap::IdlError&) {
    // DecodeCdr accepts only the plain CDR encapsulations 0x0000 / 0x0001; Fast CDR also takes others.
    HFV_FUZZ_CHECK(size >= 2 && (data[0] != 0 || data[1] > 1));
  }
}

using FuzzFn = void (*)(const uint8_t*, size_t);

#define HFV_WIRE_TYPE(T) \
  +[](const uint8_t* d, size_t n) { FuzzType<msg::T##PubSubType>("hfv::msg::" #T, d, n); }

const FuzzFn kTypes[] = {
    HFV_WIRE_TYPE(MsgHeader),      HFV_WIRE_TYPE(Clock),         HFV_WIRE_TYPE(JointState),
    HFV_WIRE_TYPE(JointCommand),   HFV_WIRE_TYPE(CartesianPose), HFV_WIRE_TYPE(WrenchSample),
    HFV_WIRE_TYPE(RawWrench),      HFV_WIRE_TYPE(FilteredWrench), HFV_WIRE_TYPE(CameraImage),
    HFV_WIRE_TYPE(Features),       HFV_WIRE_TYPE(SpotTarget),    HFV_WIRE_TYPE(SpotTargets),
    HFV_WIRE_TYPE(ControlStatus),  HFV_WIRE_TYPE(IkStatus),      HFV_WIRE_TYPE(Directive),
    HFV_WIRE_TYPE(TaskState),      HFV_WIRE_TYPE(LandmarkColours), HFV_WIRE_TYPE(GroundTruth),
    HFV_WIRE_TYPE(SimStatus),      HFV_WIRE_TYPE(Heartbeat),     HFV_WIRE_TYPE(ForceTare),
    HFV_WIRE_TYPE(OperatorCommand),
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  constexpr size_t kTypeCount = sizeof(kTypes) / sizeof(kTypes[0]);
  kTypes[data[0] % kTypeCount](data + 1, size - 1);
  return 0;
}

#ifdef HFV_FUZZ_TARGET
// The replay build (a gtest binary): kTypes is every struct of idl/hfv.idl, so that no wire type goes unfuzzed.
#include <gtest/gtest.h>

TEST(WireFuzz, TypesAreEveryStructOfTheIdl) {
  std::ifstream idl(std::string(HFV_SOURCE_DIR) + "/idl/hfv.idl");
  ASSERT_TRUE(idl.good());
  size_t structs = 0;
  for (std::string line; std::getline(idl, line);) structs += line.rfind("struct ", 0) == 0 ? 1 : 0;
  EXPECT_EQ(sizeof(kTypes) / sizeof(kTypes[0]), structs);
  EXPECT_EQ(structs, 22u) << "docs/FUZZING.md counts 22 wire types";
}
#endif
