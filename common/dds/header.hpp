// Filling and reading the common MsgHeader of every wire type (idl/hfv.idl).
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>

namespace hfv::dds {

/// Sets source time [ns], tick and frame id (truncated to the field, NUL-terminated). seq is set by Writer.
template <class Msg>
void Stamp(Msg& msg, uint64_t tick, int64_t stamp_ns, const char* frame_id = "") {
  auto& h = msg.header();
  h.tick(tick);
  h.stamp_ns(stamp_ns);
  auto& f = h.frame_id();
  f.fill('\0');
  std::strncpy(f.data(), frame_id, f.size() - 1);
}

/// The frame id of a header as a string.
template <class Header>
std::string FrameId(const Header& h) {
  const auto& f = h.frame_id();
  return std::string(f.data(), std::find(f.begin(), f.end(), '\0'));
}

/// Copies a NUL-terminated string into a char[N] field.
template <class CharArray>
void SetFixedString(CharArray& field, const std::string& value) {
  field.fill('\0');
  std::copy_n(value.begin(), std::min(value.size(), field.size() - 1), field.begin());
}

}  // namespace hfv::dds
