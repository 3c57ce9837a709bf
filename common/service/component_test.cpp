#include "service/component.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <deque>
#include <vector>

#include "service/service.hpp"

namespace hfv::service {
namespace {

// A port over a script of sample ticks: nothing waits, a missing sample is a timeout at once.
class ScriptPort final : public InputPort {
 public:
  ScriptPort(const char* topic, std::deque<uint64_t> ticks) : InputPort(topic), queue_(std::move(ticks)) {}
  bool latest_have = true, latest_fresh = true, next_fresh = true;

  bool Matched() const override { return true; }
  bool PeekTick(std::chrono::milliseconds, uint64_t* tick) override {
    if (queue_.empty()) return false;
    *tick = queue_.front();
    return true;
  }
  TickWait Take(uint64_t tick, std::chrono::milliseconds) override {
    while (!queue_.empty()) {
      if (queue_.front() > tick) return TickWait::kAhead;
      const bool match = queue_.front() == tick;
      sample_ = queue_.front();
      queue_.pop_front();
      if (match) {
        Mark(true, true);
        return TickWait::kReady;
      }
    }
    return TickWait::kTimeout;
  }
  bool TakeNext(std::chrono::milliseconds, int64_t) override {
    if (queue_.empty()) return false;
    sample_ = queue_.front();
    queue_.pop_front();
    Mark(true, next_fresh);
    return true;
  }
  void TakeLatest(std::chrono::steady_clock::time_point, int64_t) override { Mark(latest_have, latest_fresh); }
  uint64_t SampleTick() const override { return sample_; }
  int64_t SampleStampNs() const override { return static_cast<int64_t>(sample_) * 1000; }

 private:
  std::deque<uint64_t> queue_;
  uint64_t sample_ = 0;
};

struct Served {
  uint64_t tick;
  int64_t stamp_ns;
  bool second_have, second_fresh;
};

// Records each step; stops the driver when the first input has nothing more.
class Recorder final : public Component {
 public:
  explicit Recorder(std::vector<InputPort*> inputs) : inputs_(std::move(inputs)) {}
  std::vector<Served> served;
  std::vector<InputPort*> Inputs() override { return inputs_; }
  void Step(const StepTick& t) override {
    served.push_back({t.tick, t.stamp_ns, inputs_[1]->have(), inputs_[1]->fresh()});
  }
  void Idle() override { RequestStop(); }
  void Deactivate(const DriverStats&) override {}

 private:
  std::vector<InputPort*> inputs_;
};

// Each driver runs in a child process: the stop request it ends with is process-wide.
int Check(bool ok, const char* what) {
  if (!ok) std::fprintf(stderr, "failed: %s\n", what);
  return ok ? 0 : 1;
}

TEST(ComponentDrivers, LockstepServesEachCompleteTickAndAbandonsTheRest) {
  auto run = [] {
    ScriptPort js("js", {0, 1, 2, 3, 4});
    ScriptPort a("a", {0, 2, 3, 4});  // has moved past tick 1
    ScriptPort b("b", {0, 1, 2, 3});  // never sends tick 4
    Recorder c({&js, &a, &b});
    DriverOptions o;
    o.name = "test";
    DriverStats stats;
    RunLockstep(c, c.Inputs(), o, &stats);
    int bad = Check(c.served.size() == 3, "three ticks served");
    if (c.served.size() == 3) {
      bad += Check(c.served[0].tick == 0 && c.served[1].tick == 2 && c.served[2].tick == 3, "ticks 0, 2, 3");
      bad += Check(c.served[1].stamp_ns == 2000, "the first input's stamp");
    }
    bad += Check(stats.abandoned == 2, "ticks 1 (ahead) and 4 (timeout) abandoned");
    std::exit(bad == 0 ? 0 : 1);
  };
  EXPECT_EXIT(run(), ::testing::ExitedWithCode(0), "");
}

TEST(ComponentDrivers, RealtimeStepsEachNewSampleWithTheNewestOfTheOthers) {
  auto run = [] {
    ScriptPort features("features", {5, 6});
    ScriptPort js("js", {});
    js.latest_fresh = false;
    Recorder c({&features, &js});
    DriverOptions o;
    o.name = "test";
    RunRealtime(c, c.Inputs(), o);
    int bad = Check(c.served.size() == 2, "two steps");
    if (c.served.size() == 2) {
      bad += Check(c.served[0].tick == 5 && c.served[1].tick == 6, "the first input's ticks");
      bad += Check(c.served[0].second_have && !c.served[0].second_fresh, "the other input had, stale");
    }
    std::exit(bad == 0 ? 0 : 1);
  };
  EXPECT_EXIT(run(), ::testing::ExitedWithCode(0), "");
}

}  // namespace
}  // namespace hfv::service
