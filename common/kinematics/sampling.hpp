// Random joint configurations within a chain's limits, for tests and benchmarks (not real-time code).
#pragma once

#include <algorithm>
#include <random>

#include "kinematics/dh_chain.hpp"

namespace hfv::kinematics {

/// Uniform within the joint limits, with every prismatic joint at least `min_insertion_m` (docs/METHOD.md §Facts:
/// keep the PSM's insertion above ~0.03 m, away from the singularity at q3 = 0.0156 m).
template <class Rng>
JointVector SampleWithinLimits(const ChainModel& model, Rng& rng, double min_insertion_m) {
  JointVector q(model.NumJoints());
  for (int i = 0; i < model.NumJoints(); ++i) {
    double lo = model.LowerLimits()[i];
    if (model.Joint(i).type == JointType::kPrismatic) lo = std::max(lo, min_insertion_m);
    q[i] = std::uniform_real_distribution<double>(lo, model.UpperLimits()[i])(rng);
  }
  return q;
}

}  // namespace hfv::kinematics
