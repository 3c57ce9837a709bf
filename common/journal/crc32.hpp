// CRC-32 (IEEE 802.3 / zlib / PNG: reflected polynomial 0xEDB88320, initial and final XOR 0xFFFFFFFF).
// Real-time safe (table lookup, no allocation).
#pragma once

#include <cstddef>
#include <cstdint>

namespace hfv::journal {

/// CRC of `size` bytes at `data`, continuing from `crc` (0 to start): Crc32(b, Crc32(a)) == Crc32(a + b).
uint32_t Crc32(const void* data, size_t size, uint32_t crc = 0);

}  // namespace hfv::journal
