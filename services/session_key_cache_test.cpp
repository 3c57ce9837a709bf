// session_key_cache.cpp, linked into this test as into every service: the DDS Security session key derivation it
// defines is the one found first, gives the library's own keys for every input, and computes a key once per thread.
// (That the library really calls it in a secured exchange, and that the samples still decode, is security_test's
// `SessionKeysAreDerivedOncePerSession`.)
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <random>
#include <thread>

#include "session_key_cache.hpp"

namespace {

using Key = std::array<std::uint8_t, 32>;
using DeriveFn = void (*)(void*, Key*, bool, const Key*, const Key*, std::uint32_t, int);

const char* Symbol() { return hfv::services::SessionKeyDerivationSymbol(); }

DeriveFn First() { return reinterpret_cast<DeriveFn>(dlsym(RTLD_DEFAULT, Symbol())); }
DeriveFn Library() { return reinterpret_cast<DeriveFn>(dlsym(RTLD_NEXT, Symbol())); }

// The transform object the member function is called on (it reads nothing of it).
alignas(64) unsigned char g_transform[256];

Key Derive(DeriveFn f, bool receiver_specific, const Key& master_key, const Key& master_salt, std::uint32_t id,
           int key_len) {
  Key out;
  out.fill(0xa5);
  f(g_transform, &out, receiver_specific, &master_key, &master_salt, id, key_len);
  return out;
}

Key RandomKey(std::mt19937_64& rng) {
  Key k;
  for (auto& b : k) b = static_cast<std::uint8_t>(rng());
  return k;
}

class SessionKeyCache : public ::testing::Test {
 protected:
  void SetUp() override {
    // The library is loaded (and its derivation found after ours) only if something of it is used.
    ASSERT_NE(eprosima::fastdds::dds::DomainParticipantFactory::get_instance(), nullptr);
    ASSERT_NE(First(), nullptr) << Symbol();
    ASSERT_NE(Library(), nullptr) << "Fast DDS's own " << Symbol() << " not found";
  }
};

TEST_F(SessionKeyCache, TheCacheIsTheDefinitionFoundFirst) {
  EXPECT_NE(First(), Library()) << "the library's derivation comes first: the cache is not linked";
}

TEST_F(SessionKeyCache, GivesTheLibrarysKeysForEveryInput) {
  std::mt19937_64 rng(20261225);
  int compared = 0;
  for (int i = 0; i < 200; ++i) {
    const Key master_key = RandomKey(rng), master_salt = RandomKey(rng);
    const std::uint32_t id = static_cast<std::uint32_t>(rng());
    for (const bool receiver_specific : {false, true}) {
      for (const int key_len : {16, 32}) {
        const Key want = Derive(Library(), receiver_specific, master_key, master_salt, id, key_len);
        EXPECT_EQ(Derive(First(), receiver_specific, master_key, master_salt, id, key_len), want);
        EXPECT_EQ(Derive(First(), receiver_specific, master_key, master_salt, id, key_len), want) << "from the table";
        ++compared;
      }
    }
  }
  // Inputs that differ in one place only give other keys, from the table as well.
  const Key k = RandomKey(rng), s = RandomKey(rng);
  Key k2 = k, s2 = s;
  k2[31] ^= 1;  // beyond a 16-byte key: the same key at 16 bytes, another at 32
  s2[0] ^= 1;
  const Key base = Derive(First(), false, k, s, 7, 32);
  EXPECT_NE(Derive(First(), false, k2, s, 7, 32), base);
  EXPECT_EQ(Derive(First(), false, k2, s, 7, 16), Derive(Library(), false, k, s, 7, 16));
  EXPECT_NE(Derive(First(), false, k, s2, 7, 32), base);
  EXPECT_NE(Derive(First(), false, k, s, 8, 32), base);
  EXPECT_NE(Derive(First(), true, k, s, 7, 32), base);
  EXPECT_EQ(compared, 800);
}

TEST_F(SessionKeyCache, ComputesAKeyOncePerThread) {
  std::mt19937_64 rng(7);
  const Key master_key = RandomKey(rng), master_salt = RandomKey(rng);
  const auto before = hfv::services::SessionKeyCacheCountsNow();
  const Key first = Derive(First(), false, master_key, master_salt, 41, 32);
  for (int i = 0; i < 99; ++i) EXPECT_EQ(Derive(First(), false, master_key, master_salt, 41, 32), first);
  Derive(First(), false, master_key, master_salt, 42, 32);  // the next session
  const auto mid = hfv::services::SessionKeyCacheCountsNow();
  EXPECT_EQ(mid.derivations - before.derivations, 101u);
  EXPECT_EQ(mid.misses - before.misses, 2u);
  // Another thread has a table of its own: one computation there, the same key.
  Key other{};
  std::thread t([&] {
    for (int i = 0; i < 10; ++i) other = Derive(First(), false, master_key, master_salt, 41, 32);
  });
  t.join();
  EXPECT_EQ(other, first);
  const auto after = hfv::services::SessionKeyCacheCountsNow();
  EXPECT_EQ(after.derivations - mid.derivations, 10u);
  EXPECT_EQ(after.misses - mid.misses, 1u);
  EXPECT_EQ(after.passed_on, before.passed_on);
}

TEST_F(SessionKeyCache, MoreSessionsThanTheTableHoldsAreStillRight) {
  std::mt19937_64 rng(11);
  const Key master_key = RandomKey(rng), master_salt = RandomKey(rng);
  for (int round = 0; round < 3; ++round) {
    for (std::uint32_t id = 0; id < 40; ++id) {
      EXPECT_EQ(Derive(First(), true, master_key, master_salt, id, 32),
                Derive(Library(), true, master_key, master_salt, id, 32));
    }
  }
}

TEST_F(SessionKeyCache, AKeyLengthItWasNotWrittenForGoesToTheLibrary) {
  std::mt19937_64 rng(3);
  const Key master_key = RandomKey(rng), master_salt = RandomKey(rng);
  const auto before = hfv::services::SessionKeyCacheCountsNow();
  EXPECT_EQ(Derive(First(), false, master_key, master_salt, 5, 0),
            Derive(Library(), false, master_key, master_salt, 5, 0));
  EXPECT_EQ(hfv::services::SessionKeyCacheCountsNow().passed_on - before.passed_on, 1u);
}

}  // namespace
