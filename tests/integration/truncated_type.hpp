// A stand-in for a wire type (same type name, so it matches the real readers) whose writer sends a truncated
// CDR payload: the encapsulation and 8 bytes of zeros, far short of any hfv message. A reader fails to
// deserialise it (Fast CDR NotEnoughMemoryException), counts it and drops it. For malformed-sample fault tests.
#pragma once

#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastrtps/rtps/common/SerializedPayload.h>

#include <cstring>
#include <functional>

namespace hfv::testing {

template <class PST>
class TruncatedSampleType : public eprosima::fastdds::dds::TopicDataType {
 public:
  using Msg = typename PST::type;
  static constexpr uint32_t kPayloadBytes = 4 + 8;

  TruncatedSampleType() {
    PST real;
    setName(real.getName());
    m_typeSize = real.m_typeSize;
    m_isGetKeyDefined = false;
  }
  bool serialize(void*, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override {
    std::memset(payload->data, 0, kPayloadBytes);
    payload->data[1] = 0x01;  // CDR little endian
    payload->length = kPayloadBytes;
    payload->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t*, void*) override { return false; }
  std::function<uint32_t()> getSerializedSizeProvider(void*) override { return [] { return kPayloadBytes; }; }
  void* createData() override { return new Msg(); }
  void deleteData(void* data) override { delete static_cast<Msg*>(data); }
  bool getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) override { return false; }
};

}  // namespace hfv::testing
