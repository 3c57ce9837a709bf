// session_key_cache.cpp, linked into every service executable: DDS Security's session keys derived once per session
// and thread. What it has done so far, for its test and for a curious reader.
#pragma once

#include <cstdint>

namespace hfv::services {

struct SessionKeyCacheCounts {
  std::uint64_t derivations = 0;  ///< session keys the library asked for
  std::uint64_t misses = 0;       ///< of them computed (not in the thread's table)
  std::uint64_t passed_on = 0;    ///< of them left to the library's own definition (input not handled here)
};

SessionKeyCacheCounts SessionKeyCacheCountsNow();

/// The library symbol the cache defines (the transform's session key derivation).
const char* SessionKeyDerivationSymbol();

}  // namespace hfv::services
