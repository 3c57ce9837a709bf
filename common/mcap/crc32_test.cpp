// Both CRC-32 entry points (hfv::mcap::Crc32 and hfv::journal::Crc32, each over zlib's crc32_z): the standard
// check value, agreement with an independent table implementation over random lengths, alignments and split
// points, and no heap allocation on any call, the first one included.
//
// Allocation is counted by testing/alloc_count.hpp (malloc and its relatives interposed in this executable). A
// positive control checks that the counter sees an allocation, so a zero is not the counter's blind spot.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "journal/crc32.hpp"
#include "mcap/crc32.hpp"
#include "mcap/crc32_reference.hpp"
#include "testing/alloc_count.hpp"

namespace {

using hfv::mcap::reference::Bytewise;

// Allocations made by `f` (called once).
template <typename F>
long AllocationsOf(F&& f) {
  hfv::testing::StartCountingAllocations();
  f();
  return hfv::testing::StopCountingAllocations();
}

// Declared first so that it is the first test to run: the first CRC of the process, where a library that
// builds its tables lazily would allocate or initialise them.
TEST(Crc32, NoCallAllocatesTheFirstOneIncluded) {
  std::vector<uint8_t> data(1 << 20);
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<uint8_t>(i * 2654435761u >> 24);
  volatile uint32_t sink = 0;
  EXPECT_EQ(AllocationsOf([&] { sink = sink + hfv::journal::Crc32(data.data(), data.size()); }), 0);
  EXPECT_EQ(AllocationsOf([&] { sink = sink + hfv::mcap::ComputeCrc32(data.data(), data.size()); }), 0);
  EXPECT_EQ(AllocationsOf([&] {
              hfv::mcap::Crc32 crc;
              for (size_t at = 0; at < data.size(); at += 4093) {
                crc.Update(data.data() + at, std::min<size_t>(4093, data.size() - at));
              }
              sink = sink + crc.Value();
            }),
            0);
  // Positive control: the counter sees an allocation made through operator new and one through malloc.
  EXPECT_GE(AllocationsOf([&] {
              auto* v = new std::vector<uint8_t>(64);
              sink = sink + (*v)[0];
              delete v;
            }),
            1);
  EXPECT_GE(AllocationsOf([&] {
              void* volatile p = std::malloc(32);
              std::free(p);
            }),
            1);
}

TEST(Crc32, MatchesTheStandardCheckValue) {
  const std::string s = "123456789";
  EXPECT_EQ(hfv::journal::Crc32(s.data(), s.size()), 0xCBF43926u);  // CRC-32/ISO-HDLC, the zlib and MCAP CRC
  EXPECT_EQ(hfv::mcap::ComputeCrc32(s.data(), s.size()), 0xCBF43926u);
  EXPECT_EQ(Bytewise(s.data(), s.size()), 0xCBF43926u);
  EXPECT_EQ(hfv::mcap::reference::SlicingBy4(s.data(), s.size()), 0xCBF43926u);
}

TEST(Crc32, EmptyInputLeavesTheCrcUnchanged) {
  EXPECT_EQ(hfv::journal::Crc32(nullptr, 0), 0u);
  EXPECT_EQ(hfv::journal::Crc32(nullptr, 0, 0x12345678u), 0x12345678u);
  hfv::mcap::Crc32 crc;
  crc.Update("abc", 3);
  const uint32_t abc = crc.Value();
  crc.Update(nullptr, 0);
  EXPECT_EQ(crc.Value(), abc);
  EXPECT_EQ(hfv::mcap::ComputeCrc32(nullptr, 0), 0u);
}

// Random lengths (0..3000 bytes), start offsets (alignment) and split points, fixed seed: both entry points,
// whole and chained, equal the byte-at-a-time table implementation.
TEST(Crc32, AgreesWithATableImplementationWholeAndChained) {
  std::mt19937 rng(18);
  std::vector<uint8_t> buf(3100);
  for (auto& b : buf) b = static_cast<uint8_t>(rng());
  for (int trial = 0; trial < 2000; ++trial) {
    const size_t offset = rng() % 8;
    const size_t n = rng() % 3001;
    const size_t split = n == 0 ? 0 : rng() % (n + 1);
    const uint8_t* p = buf.data() + offset;
    const uint32_t expected = Bytewise(p, n);
    SCOPED_TRACE("offset " + std::to_string(offset) + " n " + std::to_string(n) + " split " + std::to_string(split));
    ASSERT_EQ(hfv::journal::Crc32(p, n), expected);
    ASSERT_EQ(hfv::journal::Crc32(p + split, n - split, hfv::journal::Crc32(p, split)), expected);
    ASSERT_EQ(hfv::mcap::ComputeCrc32(p, n), expected);
    hfv::mcap::Crc32 crc;
    crc.Update(p, split);
    const hfv::mcap::Crc32 before = crc;  // a copy keeps the CRC so far, as the MCAP reader relies on
    crc.Update(p + split, n - split);
    ASSERT_EQ(crc.Value(), expected);
    ASSERT_EQ(before.Value(), Bytewise(p, split));
    crc.Reset();
    crc.Update(p, n);
    ASSERT_EQ(crc.Value(), expected);
  }
}

}  // namespace
