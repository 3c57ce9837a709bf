// A histogram of latencies [ns] for a run's log: 10 us bins up to 100 ms, beyond that one overflow bin, with the
// maximum, where it happened, and where the first slow ones (kSlowNs or more) happened.
//
// Real-time safety: fixed storage (about 80 kB: keep it off small stacks); Add allocates nothing and never throws.
// Not thread-safe: one thread adds and reads.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace hfv::metrics {

class LatencyHistogram {
 public:
  static constexpr std::int64_t kBinNs = 10'000;     ///< bin width
  static constexpr int kBins = 10'001;              ///< [0, 100 ms) in 10 us bins, then the overflow bin
  static constexpr std::int64_t kSlowNs = 10'000'000;  ///< a latency this long or longer is slow
  static constexpr std::size_t kSlowKept = 8;        ///< where the first slow ones happened, at most this many

  /// One latency [ns] (a negative one counts as 0 in the bins); `at` says where it happened (e.g. the tick),
  /// kept for the largest and for the first kSlowKept slow ones. Real-time safe.
  void Add(std::int64_t ns, std::uint64_t at = 0);

  std::uint64_t Count() const { return n_; }
  double MaxUs() const { return max_ns_ * 1e-3; }
  /// Where the largest happened (the first of equal ones); 0 when empty.
  std::uint64_t MaxAt() const { return max_at_; }
  /// The maximum of all but the first added [us] (0 with fewer than two).
  double MaxAfterFirstUs() const { return max_later_ns_ * 1e-3; }
  /// How many were kSlowNs or more, to the bin's resolution.
  std::uint64_t CountSlow() const;
  /// Where the first slow ones happened, as "a, b, c" (empty: none).
  std::string SlowAt() const;
  /// The upper edge of the bin holding quantile q (0..1; the sample of rank ceil(q n), at least 1) [us]; the
  /// maximum when that is the overflow bin; 0 when empty.
  double QuantileUs(double q) const;

 private:
  std::array<std::uint64_t, kBins> bins_{};
  std::uint64_t n_ = 0;
  std::int64_t max_ns_ = 0;
  std::uint64_t max_at_ = 0;
  std::int64_t max_later_ns_ = 0;
  std::array<std::uint64_t, kSlowKept> slow_at_{};
  std::size_t slow_n_ = 0;
};

}  // namespace hfv::metrics
