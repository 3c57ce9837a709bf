// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, the zlib / MCAP one), incremental.
#pragma once

#include <cstddef>
#include <cstdint>

namespace hfv::mcap {

/// Running CRC-32: Update() any number of times, Value() at any point (does not end the computation).
class Crc32 {
 public:
  void Update(const void* data, size_t n);
  uint32_t Value() const { return state_ ^ 0xFFFFFFFFu; }
  void Reset() { state_ = 0xFFFFFFFFu; }

 private:
  uint32_t state_ = 0xFFFFFFFFu;
};

/// CRC-32 of one buffer.
uint32_t ComputeCrc32(const void* data, size_t n);

}  // namespace hfv::mcap
