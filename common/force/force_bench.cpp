// Force chain time per sample (label bench, not asserted): sensor model + conditioner on the default config,
// and one 33-sample tick with its report (what hfv-force does per raw message).
#include <benchmark/benchmark.h>

#include <cmath>

#include "config/system_config.hpp"
#include "force/force_chain.hpp"
#include "model/force_params.hpp"

namespace {

hfv::force::ForceChainParams DefaultParams() {
  return hfv::model::MakeForceChainParams(hfv::config::LoadSystemConfig("configs/default.pbtxt"));
}

void BM_ForceChainPerSample(benchmark::State& state) {
  hfv::force::ForceChain chain(DefaultParams());
  hfv::force::Wrench w = hfv::force::Wrench::Zero();
  int64_t t = 0;
  for (auto _ : state) {
    w[2] = 0.5 + 0.1 * std::sin(t * 1e-8);
    benchmark::DoNotOptimize(chain.PushTrue(w, t));
    t += 1000000;
  }
}
BENCHMARK(BM_ForceChainPerSample);

void BM_ForceChainPerTick(benchmark::State& state) {
  hfv::force::ForceChain chain(DefaultParams());
  hfv::force::Wrench w = hfv::force::Wrench::Zero();
  int64_t t = 0;
  for (auto _ : state) {
    for (int i = 0; i < 33; ++i, t += 1000000) {
      w[2] = 0.5 + 0.1 * std::sin(t * 1e-8);
      chain.PushTrue(w, t);
    }
    benchmark::DoNotOptimize(chain.Report(t - 1000000));
  }
}
BENCHMARK(BM_ForceChainPerTick);

}  // namespace

BENCHMARK_MAIN();
