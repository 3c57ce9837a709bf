#include "journal/crc32.hpp"

#include <zlib.h>

namespace hfv::journal {

// zlib's crc32 takes and returns the finished CRC (it applies both XORs itself), so it chains as ours does.
uint32_t Crc32(const void* data, size_t size, uint32_t crc) {
  if (size == 0) return crc;  // zlib reads no byte then, but a null buffer would mean "the initial value" to it
  return static_cast<uint32_t>(crc32_z(crc, static_cast<const Bytef*>(data), size));
}

}  // namespace hfv::journal
