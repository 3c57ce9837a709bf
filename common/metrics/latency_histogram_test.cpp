// The latency histogram's bins, quantiles, overflow and slow list on latencies whose answers are known.
#include "metrics/latency_histogram.hpp"

#include <gtest/gtest.h>

#include <memory>

namespace hfv::metrics {
namespace {

TEST(LatencyHistogram, EmptyReadsZero) {
  const auto h = std::make_unique<LatencyHistogram>();
  EXPECT_EQ(h->Count(), 0u);
  EXPECT_EQ(h->QuantileUs(0.5), 0.0);
  EXPECT_EQ(h->MaxUs(), 0.0);
  EXPECT_EQ(h->CountSlow(), 0u);
  EXPECT_EQ(h->SlowAt(), "");
}

TEST(LatencyHistogram, QuantileIsTheUpperEdgeOfItsBin) {
  const auto h = std::make_unique<LatencyHistogram>();
  // 100 latencies, 1 us .. 100 us; bin k is [10 k, 10 k + 10) us.
  for (int us = 1; us <= 100; ++us) h->Add(us * 1000, static_cast<std::uint64_t>(us));
  EXPECT_EQ(h->Count(), 100u);
  // Bin 0 = [0, 10 us) holds 1..9 us; rank 9 is the last of it.
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.085), 10.0);
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.095), 20.0);  // rank 10: 10 us, bin 1
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.5), 60.0);    // rank 50: 50 us, bin 5 = [50, 60)
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.985), 100.0);  // rank 99: 99 us, bin 9
  EXPECT_DOUBLE_EQ(h->QuantileUs(1.0), 110.0);    // rank 100: 100 us, bin 10
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.0), 10.0);    // rank 0 counts as 1
  EXPECT_DOUBLE_EQ(h->MaxUs(), 100.0);
  EXPECT_EQ(h->MaxAt(), 100u);
  EXPECT_EQ(h->CountSlow(), 0u);
}

TEST(LatencyHistogram, ABinEdgeBelongsToTheBinAbove) {
  const auto h = std::make_unique<LatencyHistogram>();
  h->Add(9'999);
  EXPECT_DOUBLE_EQ(h->QuantileUs(1.0), 10.0);
  h->Add(10'000);
  EXPECT_DOUBLE_EQ(h->QuantileUs(1.0), 20.0);
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.5), 10.0);
}

TEST(LatencyHistogram, NegativeLatenciesCountInTheFirstBin) {
  const auto h = std::make_unique<LatencyHistogram>();
  h->Add(-5'000, 7);
  EXPECT_EQ(h->Count(), 1u);
  EXPECT_DOUBLE_EQ(h->QuantileUs(1.0), 10.0);
  EXPECT_DOUBLE_EQ(h->MaxUs(), 0.0);  // the maximum starts at 0
  EXPECT_EQ(h->MaxAt(), 0u);
}

TEST(LatencyHistogram, OverflowReadsTheMaximum) {
  const auto h = std::make_unique<LatencyHistogram>();
  h->Add(50'000);             // 50 us
  h->Add(250'000'000, 42);    // 250 ms: beyond the last bin's 100 ms
  h->Add(150'000'000, 43);    // 150 ms
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.3), 60.0);
  EXPECT_DOUBLE_EQ(h->QuantileUs(0.9), 250'000.0);
  EXPECT_DOUBLE_EQ(h->MaxUs(), 250'000.0);
  EXPECT_EQ(h->MaxAt(), 42u);
  // Just below 100 ms is still a regular bin: its upper edge, 100 ms.
  const auto g = std::make_unique<LatencyHistogram>();
  g->Add(99'999'999);
  EXPECT_DOUBLE_EQ(g->QuantileUs(1.0), 100'000.0);
}

TEST(LatencyHistogram, MaxAfterFirstLeavesOutTheFirst) {
  const auto h = std::make_unique<LatencyHistogram>();
  h->Add(30'000'000, 0);  // the first: 30 ms
  EXPECT_DOUBLE_EQ(h->MaxAfterFirstUs(), 0.0);
  h->Add(2'000'000, 1);
  h->Add(3'000'000, 2);
  EXPECT_DOUBLE_EQ(h->MaxAfterFirstUs(), 3'000.0);
  EXPECT_DOUBLE_EQ(h->MaxUs(), 30'000.0);
  EXPECT_EQ(h->MaxAt(), 0u);
}

TEST(LatencyHistogram, SlowOnesAreCountedAndTheFirstEightListed) {
  const auto h = std::make_unique<LatencyHistogram>();
  h->Add(9'999'999, 1);  // just below 10 ms: not slow
  for (std::uint64_t at = 10; at < 20; ++at) h->Add(LatencyHistogram::kSlowNs, at);
  h->Add(500'000'000, 99);  // overflow counts as slow too
  EXPECT_EQ(h->CountSlow(), 11u);
  EXPECT_EQ(h->SlowAt(), "10, 11, 12, 13, 14, 15, 16, 17");
}

}  // namespace
}  // namespace hfv::metrics
