// CRC-32 throughput (label bench, numbers only, not asserted): zlib's crc32_z, which hfv::mcap::Crc32 and
// hfv::journal::Crc32 now call, against the two table implementations they replaced, measured in the same run
// (common/mcap/crc32_reference.hpp). Sizes: a journal record's header (4 B) and a typical record (64 B), an
// MCAP message record (256 B, 4 KiB) and a chunk (256 KiB, 1 MiB), plus the two patterns the files make: a journal
// record (CRC of its 4 length bytes, then of a 48-byte payload) and an MCAP chunk as the writer handles it (CRC
// of the 256 KiB of records, then the data-section CRC over the 9-byte record prefix and the chunk's 256 KiB
// body). Bytes per second is the figure to compare;
// the last lines print zlib's CPU time as a fraction of each baseline's, per size (CPU time, not wall time: on a
// shared machine the wall time of a few nanoseconds includes other processes' turns).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "journal/crc32.hpp"
#include "mcap/crc32.hpp"
#include "mcap/crc32_reference.hpp"

namespace {

const std::vector<uint8_t>& Data() {
  static const std::vector<uint8_t> data = [] {
    std::vector<uint8_t> d(1 << 20);
    uint32_t x = 0x9E3779B9u;
    for (auto& b : d) {
      x ^= x << 13;
      x ^= x >> 17;
      x ^= x << 5;
      b = static_cast<uint8_t>(x);
    }
    return d;
  }();
  return data;
}

template <uint32_t (*Crc)(const void*, size_t)>
void BM_Crc(benchmark::State& state) {
  const auto n = static_cast<size_t>(state.range(0));
  const uint8_t* p = Data().data();
  for (auto _ : state) benchmark::DoNotOptimize(Crc(p, n));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
}

uint32_t Zlib(const void* p, size_t n) { return hfv::mcap::ComputeCrc32(p, n); }
uint32_t Bytewise(const void* p, size_t n) { return hfv::mcap::reference::Bytewise(p, n); }
uint32_t SlicingBy4(const void* p, size_t n) { return hfv::mcap::reference::SlicingBy4(p, n); }

uint32_t ZlibFrom(const void* p, size_t n, uint32_t crc) { return hfv::journal::Crc32(p, n, crc); }
uint32_t BytewiseFrom(const void* p, size_t n, uint32_t crc) { return hfv::mcap::reference::Bytewise(p, n, crc); }
uint32_t SlicingBy4From(const void* p, size_t n, uint32_t crc) {
  return hfv::mcap::reference::SlicingBy4(p, n, crc);
}

// One journal record: two CRCs (length bytes, payload). The size column is the record's 4 + 48 bytes.
template <uint32_t (*Crc)(const void*, size_t, uint32_t)>
void BM_JournalRecord(benchmark::State& state) {
  const uint8_t* p = Data().data();
  for (auto _ : state) {
    benchmark::DoNotOptimize(Crc(p, 4, 0));
    benchmark::DoNotOptimize(Crc(p + 4, 48, 0));
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * 52);
}

// One 256 KiB chunk as common/mcap's writer handles it: the chunk's own CRC, then the running data-section CRC
// over the record prefix and the body. The size column is the 2 x 256 KiB + 9 bytes CRC'd.
template <uint32_t (*Crc)(const void*, size_t, uint32_t)>
void BM_McapChunk(benchmark::State& state) {
  const uint8_t* p = Data().data();
  const size_t n = 256 << 10;
  uint32_t data_crc = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(Crc(p, n, 0));
    data_crc = Crc(p + n, 9, data_crc);
    data_crc = Crc(p, n, data_crc);
    benchmark::DoNotOptimize(data_crc);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(2 * n + 9));
}

void Sizes(benchmark::internal::Benchmark* b) {
  for (int64_t n : {4, 64, 256, 4096, 256 << 10, 1 << 20}) b->Arg(n);
}
BENCHMARK(BM_Crc<Zlib>)->Name("crc32/zlib")->Apply(Sizes);
BENCHMARK(BM_Crc<SlicingBy4>)->Name("crc32/slicing_by_4_was_mcap")->Apply(Sizes);
BENCHMARK(BM_Crc<Bytewise>)->Name("crc32/bytewise_was_journal")->Apply(Sizes);
BENCHMARK(BM_JournalRecord<ZlibFrom>)->Name("journal_record/zlib/52");
BENCHMARK(BM_JournalRecord<SlicingBy4From>)->Name("journal_record/slicing_by_4_was_mcap/52");
BENCHMARK(BM_JournalRecord<BytewiseFrom>)->Name("journal_record/bytewise_was_journal/52");
BENCHMARK(BM_McapChunk<ZlibFrom>)->Name("mcap_chunk/zlib/524297");
BENCHMARK(BM_McapChunk<SlicingBy4From>)->Name("mcap_chunk/slicing_by_4_was_mcap/524297");
BENCHMARK(BM_McapChunk<BytewiseFrom>)->Name("mcap_chunk/bytewise_was_journal/524297");

// Collects the real time per iteration of every run to print the ratios at the end.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      // With --benchmark_repetitions the median is taken; otherwise the single run.
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name != "median") continue;
      const std::string name = r.run_name.str();  // e.g. "crc32/zlib/4096": pattern / implementation / bytes
      const auto first = name.find('/'), last = name.rfind('/');
      times_[{name.substr(0, first), std::stol(name.substr(last + 1))}][name.substr(first + 1, last - first - 1)] =
          r.GetAdjustedCPUTime();
    }
    ConsoleReporter::ReportRuns(runs);
  }
  void PrintRatios() const {
    std::printf("\nzlib's CPU time per CRC as a fraction of the baseline's (below 1: zlib is faster)\n");
    std::printf("%-15s %10s %22s %22s\n", "pattern", "bytes", "vs slicing-by-4 (mcap)", "vs bytewise (journal)");
    for (const auto& [key, t] : times_) {
      auto at = [&](const char* k) { auto it = t.find(k); return it == t.end() ? 0.0 : it->second; };
      const double z = at("zlib"), s = at("slicing_by_4_was_mcap"), b = at("bytewise_was_journal");
      if (z <= 0 || s <= 0 || b <= 0) continue;
      std::printf("%-15s %10ld %22.3f %22.3f\n", key.first.c_str(), key.second, z / s, z / b);
    }
  }

 private:
  // (pattern, bytes) -> implementation -> CPU time per iteration
  std::map<std::pair<std::string, long>, std::map<std::string, double>> times_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintRatios();
  benchmark::Shutdown();
  return 0;
}
