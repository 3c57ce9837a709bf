#include "metrics/latency_histogram.hpp"

#include <algorithm>
#include <cmath>

namespace hfv::metrics {

void LatencyHistogram::Add(std::int64_t ns, std::uint64_t at) {
  const std::int64_t bin = std::max<std::int64_t>(0, ns) / kBinNs;
  bins_[static_cast<std::size_t>(std::min<std::int64_t>(bin, kBins - 1))]++;
  n_++;
  if (ns > max_ns_) {
    max_ns_ = ns;
    max_at_ = at;
  }
  if (ns >= kSlowNs && slow_n_ < slow_at_.size()) slow_at_[slow_n_++] = at;
  if (n_ > 1) max_later_ns_ = std::max(max_later_ns_, ns);
}

std::uint64_t LatencyHistogram::CountSlow() const {
  std::uint64_t over = 0;
  for (std::int64_t i = kSlowNs / kBinNs; i < kBins; ++i) over += bins_[static_cast<std::size_t>(i)];
  return over;
}

std::string LatencyHistogram::SlowAt() const {
  std::string list;
  for (std::size_t i = 0; i < slow_n_; ++i) list += (i ? ", " : "") + std::to_string(slow_at_[i]);
  return list;
}

double LatencyHistogram::QuantileUs(double q) const {
  if (n_ == 0) return 0.0;
  const std::uint64_t rank = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(n_)));
  std::uint64_t seen = 0;
  for (int i = 0; i < kBins; ++i) {
    seen += bins_[static_cast<std::size_t>(i)];
    if (seen >= std::max<std::uint64_t>(rank, 1)) return i == kBins - 1 ? MaxUs() : (i + 1) * kBinNs * 1e-3;
  }
  return MaxUs();
}

}  // namespace hfv::metrics
