// CRC-32 (IEEE 802.3 / zlib / PNG: reflected polynomial 0xEDB88320, initial and final XOR 0xFFFFFFFF), computed
// by zlib's crc32_z. Real-time safe: no allocation, no lock (crc32_test checks the first, crc32_bench the cost).
#pragma once

#include <cstddef>
#include <cstdint>

namespace hfv::journal {

/// CRC of `size` bytes at `data`, continuing from `crc` (0 to start): Crc32(b, Crc32(a)) == Crc32(a + b).
uint32_t Crc32(const void* data, size_t size, uint32_t crc = 0);

}  // namespace hfv::journal
