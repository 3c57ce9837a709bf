#include "mcap/crc32.hpp"

#include <zlib.h>

namespace hfv::mcap {

void Crc32::Update(const void* data, size_t n) {
  if (n == 0) return;  // a null buffer would make zlib return its initial value
  value_ = static_cast<uint32_t>(crc32_z(value_, static_cast<const Bytef*>(data), n));
}

uint32_t ComputeCrc32(const void* data, size_t n) {
  Crc32 crc;
  crc.Update(data, n);
  return crc.Value();
}

}  // namespace hfv::mcap
