// Two table-driven CRC-32s: an independent second implementation for crc32_test to compare with, and the baseline
// of crc32_bench (docs/PERFORMANCE.md, "CRC-32"). Not for product code.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace hfv::mcap::reference {

/// tables[0] is the byte-at-a-time table of polynomial 0xEDB88320; tables[k][b] advances it by k more zero bytes.
inline const std::array<std::array<uint32_t, 256>, 4>& Tables() {
  static const auto tables = [] {
    std::array<std::array<uint32_t, 256>, 4> t{};
    for (uint32_t b = 0; b < 256; ++b) {
      uint32_t c = b;
      for (int k = 0; k < 8; ++k) c = (c & 1u) != 0 ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[0][b] = c;
    }
    for (uint32_t b = 0; b < 256; ++b) {
      for (int k = 1; k < 4; ++k) t[k][b] = (t[k - 1][b] >> 8) ^ t[0][t[k - 1][b] & 0xFFu];
    }
    return t;
  }();
  return tables;
}

/// One table lookup per byte; `crc` is a finished CRC to continue from, 0 to start.
inline uint32_t Bytewise(const void* data, size_t n, uint32_t crc = 0) {
  const auto& t = Tables()[0];
  const auto* p = static_cast<const uint8_t*>(data);
  uint32_t c = crc ^ 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) c = t[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

/// Four bytes per step with four tables; same convention as Bytewise.
inline uint32_t SlicingBy4(const void* data, size_t n, uint32_t crc = 0) {
  const auto& t = Tables();
  const auto* p = static_cast<const uint8_t*>(data);
  uint32_t c = crc ^ 0xFFFFFFFFu;
  while (n >= 4) {
    c ^= static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]) << 16 |
         static_cast<uint32_t>(p[3]) << 24;
    c = t[3][c & 0xFFu] ^ t[2][(c >> 8) & 0xFFu] ^ t[1][(c >> 16) & 0xFFu] ^ t[0][c >> 24];
    p += 4;
    n -= 4;
  }
  while (n-- > 0) c = t[0][(c ^ *p++) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

}  // namespace hfv::mcap::reference
