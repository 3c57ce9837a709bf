// Bytes -> wire message: the one deserialisation step of every hfv consumer of CDR payloads (the DDS readers
// through detail::GuardedType, hfv-report and hfv-record on recorded payloads, and the wire fuzz target).
//
// fastddsgen 2.3's PubSubType::deserialize catches only NotEnoughMemoryException; other Fast CDR exceptions
// escape from it, e.g. BadParamException for a boolean byte other than 0 or 1 (docs/METHOD.md §Network). Deserialize
// catches every Fast CDR exception and reports the payload as malformed instead.
//
// A payload is the 4-byte encapsulation header (representation id and options, CDR_BE or CDR_LE) followed by
// the CDR body, as Fast DDS puts it on the wire and hfv-record stores it. Bytes after the body are ignored.
// Header only, so that code without a participant (hfv-report) can use it.
#pragma once

#include <fastcdr/exceptions/Exception.h>
#include <fastdds/rtps/common/SerializedPayload.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace hfv::dds {

/// Deserialises `payload` into `out` with the generated type `type` (a fastddsgen PubSubType). Never throws a
/// Fast CDR exception: false for a malformed payload (too short, bad encapsulation, a boolean other than 0/1),
/// after which `out` holds a partly overwritten value and must not be used. A well-formed payload of one of
/// hfv's (plain) types allocates nothing; a malformed one costs the Fast CDR exception it throws.
template <class PST>
bool Deserialize(PST& type, eprosima::fastrtps::rtps::SerializedPayload_t& payload, typename PST::type& out) {
  try {
    return type.PST::deserialize(&payload, &out);
  } catch (const eprosima::fastcdr::exception::Exception&) {
    return false;
  }
}

/// The same for `size` bytes held elsewhere (a recorded message, a fuzz input): copies them into a payload
/// of exactly that length first (allocates).
template <class PST>
bool DeserializeBytes(PST& type, const uint8_t* data, size_t size, typename PST::type& out) {
  if (size > UINT32_MAX) return false;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<uint32_t>(size));
  if (size > 0) std::memcpy(payload.data, data, size);
  payload.length = static_cast<uint32_t>(size);
  return Deserialize(type, payload, out);
}

/// With a type support of its own (constructing one allocates its key buffer).
template <class PST>
bool DeserializeBytes(const uint8_t* data, size_t size, typename PST::type& out) {
  PST type;
  return DeserializeBytes(type, data, size, out);
}

}  // namespace hfv::dds
