// Several rigs on one DDS domain (docs/DEPLOYMENT.md): each rig's services and its observer join the DDS partition of
// their rig id (`--rig`), so two scenarios run side by side without crosstalk.
//
// Rig a (one spot of the default scene) first runs alone; then rig a again and rig b (one spot, a softer skin)
// run at the same time, on the same domain and with the same topic names. Lockstep is deterministic, so with
// no crosstalk rig a's run beside rig b is bit-identical to its solo run at every tick (tip position and peak
// true force), and rig b completes with its own figures. Any sample of one rig reaching the other (a command,
// a tick input, a clock) would change the lockstep sequence of ticks or a pose.
// Usage: rigs_test --domain N --bin DIR (the build's services/ directory).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "loop_harness.hpp"

namespace {

using hfv::testing::Loop;
using hfv::testing::LoopOptions;
using namespace std::chrono_literals;

int g_domain = 170;
std::string g_bin;

const std::string kOneSpot = "task { spots_to_visit: 1 }\nsim { lockstep_wall_timeout_s: 10 }\n";
const std::string kSoftSkin = "skin { stiffness_n_per_m: 200 }\n";

LoopOptions Options(const std::string& name, const std::string& rig, const std::string& overlay) {
  LoopOptions o;
  o.test = "rigs";
  o.name = name;
  o.rig = rig;
  // Its own heartbeat: the solo loop's observer lives on beside the second run, in rig a's partition, and its
  // keep-alive ACTIVE heartbeat under a shared name opened the second sim's start gate before the second
  // observer's readers were matched (rig a's recording then began at tick 11 to 105).
  o.heartbeat_name = "rigs_" + name;
  o.overlay = overlay;
  o.bin = g_bin;
  o.domain = g_domain;
  return o;
}

/// The first tick whose task state is DONE (0 if none).
uint64_t DoneTick(const Loop& l) {
  for (const auto& [tick, t] : l.task) {
    if (t.phase() == hfv::msg::PHASE_DONE) return tick;
  }
  return 0;
}

/// Runs until the task ends (or fails the test), then stops the services.
void RunToEnd(std::initializer_list<Loop*> loops) {
  for (Loop* l : loops) l->StartAll();
  for (Loop* l : loops) {
    // The loops run concurrently: wait for each, polling all so that no reader's history overflows.
    ASSERT_TRUE(l->WaitUntil(
        [&] {
          for (Loop* other : loops) other->Poll();
          return l->TaskEnded();
        },
        300s, "the task to end"));
  }
  for (Loop* l : loops) l->StopAll();
}

TEST(Rigs, TwoRigsOnOneDomainRunSideBySideWithoutCrosstalk) {
  Loop solo(Options("a_solo", "rig_a", kOneSpot));
  RunToEnd({&solo});
  ASSERT_FALSE(HasFatalFailure());
  hfv::testing::ExpectCompletedOnce("a_solo", solo, solo.dir() + "/journal");

  Loop a(Options("a", "rig_a", kOneSpot));
  Loop b(Options("b", "rig_b", kOneSpot + kSoftSkin));
  const auto start = hfv::testing::SteadyClock::now();
  RunToEnd({&a, &b});
  ASSERT_FALSE(HasFatalFailure());
  const double both_wall_s = hfv::testing::Seconds(hfv::testing::SteadyClock::now() - start);
  hfv::testing::ExpectCompletedOnce("a", a, a.dir() + "/journal");
  hfv::testing::ExpectCompletedOnce("b", b, b.dir() + "/journal");

  // Rig a beside rig b = rig a alone, tick for tick up to its end (the sim ticks on until the test stops it).
  const uint64_t end_tick = DoneTick(solo);
  ASSERT_EQ(DoneTick(a), end_tick) << "rig a ended at another tick beside rig b";
  // The observers' status readers keep 64 samples: under load a few ground truths can be overwritten before the
  // test takes them. Compare every tick recorded in both runs, and require nearly all of them.
  size_t differ = 0, compared = 0;
  for (const auto& [tick, row] : solo.truth) {
    if (tick > end_tick) break;
    auto it = a.truth.find(tick);
    if (it == a.truth.end()) continue;
    compared++;
    if (std::memcmp(it->second.tip, row.tip, sizeof row.tip) != 0 || it->second.peak_force_n != row.peak_force_n) {
      differ++;
    }
  }
  EXPECT_EQ(differ, 0u) << "ticks of rig a that differ from its solo run";
  EXPECT_GE(compared, (end_tick + 1) * 95 / 100) << "too few ticks recorded in both runs to compare";
  // Rig b is a different scene, and ran on its own clock: its figures are its own.
  EXPECT_NE(DoneTick(b), DoneTick(a));
  EXPECT_NE(b.PeakForce(), a.PeakForce());
  // Each observer saw only its own rig's clock: its ticks start near 0 (its reader may match a few ticks late)
  // and (but for a few lost) are contiguous.
  for (const Loop* l : {&a, &b}) {
    ASSERT_FALSE(l->truth.empty());
    EXPECT_LE(l->truth.begin()->first, (l->truth.rbegin()->first + 1) / 20) << l->options().name;
    EXPECT_GE(l->truth.size(), (l->truth.rbegin()->first - l->truth.begin()->first + 1) * 95 / 100)
        << l->options().name << ": ticks missing";
  }
  ASSERT_FALSE(solo.truth.empty());
  std::printf(
      "[rigs] rig a alone: DONE at tick %llu, peak %.4f N; beside rig b: DONE at tick %llu, peak %.4f N, %zu of "
      "%zu compared ticks differ; rig b (skin 200 N/m): DONE at tick %llu, peak %.4f N; both rigs together took %.1f s "
      "wall; the observers' ground truth starts at tick %llu (a alone), %llu (a), %llu (b)\n",
      static_cast<unsigned long long>(end_tick), solo.PeakForce(), static_cast<unsigned long long>(DoneTick(a)),
      a.PeakForce(), differ, compared, static_cast<unsigned long long>(DoneTick(b)),
      b.PeakForce(), both_wall_s, static_cast<unsigned long long>(solo.truth.begin()->first),
      static_cast<unsigned long long>(a.truth.begin()->first), static_cast<unsigned long long>(b.truth.begin()->first));
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain, {{"--bin", &g_bin}}, "rigs_test --domain N --bin BUILD/services")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
