#include "force/force_chain.hpp"

namespace hfv::force {

uint64_t ForceNoiseSeed(uint64_t random_seed) {
  uint64_t z = random_seed + 0x666f7263655f7331ull;  // "force_s1"
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

}  // namespace hfv::force
