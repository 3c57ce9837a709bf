// The q-quantile (0..1) of latencies sorted ascending [ns], in us: the sample of rank floor(q n), the last one at
// most; 0 when there are none. Shared by the benchmark binaries that summarise their own samples.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

inline double SortedQuantileUs(const std::vector<int64_t>& sorted, double q) {
  if (sorted.empty()) return 0.0;
  return sorted[std::min(sorted.size() - 1, static_cast<size_t>(q * static_cast<double>(sorted.size())))] * 1e-3;
}
