// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, the zlib / MCAP one), incremental, computed by zlib's
// crc32_z. Real-time safe: no allocation, no lock (crc32_test checks the first, crc32_bench the cost).
#pragma once

#include <cstddef>
#include <cstdint>

namespace hfv::mcap {

/// Running CRC-32: Update() any number of times, Value() at any point (does not end the computation).
/// A copy carries the CRC of every byte so far, so a reader can keep "the CRC before this record".
class Crc32 {
 public:
  void Update(const void* data, size_t n);
  uint32_t Value() const { return value_; }
  void Reset() { value_ = 0; }

 private:
  uint32_t value_ = 0;  // the finished CRC of the bytes so far (zlib's convention: 0 for none)
};

/// CRC-32 of one buffer.
uint32_t ComputeCrc32(const void* data, size_t n);

}  // namespace hfv::mcap
