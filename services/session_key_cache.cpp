// Linked into every service executable: DDS Security's session keys derived once per session and thread, not once
// per message.
//
// Why: Fast DDS 2.9.1's AES-GCM transform derives a session key from the sender's master key on every payload it
// encodes into a new session and on every payload it decodes: HMAC-SHA256 keyed with the master key over
// "SessionKey" (or "SessionReceiverKey"), the master salt and the 4-byte session id. It does so through
// EVP_PKEY_new_mac_key and EVP_DigestSign, which in OpenSSL 3 look the algorithm up anew each time: about 8 us a
// derivation here (docs/PERFORMANCE.md §Security's per-message cost), some six times the AES-GCM of a small sample
// itself. A writer keeps a session for 32 payloads (the library's default), so a reader derives the same key 32
// times over.
//
// The derivation is a function of its inputs only. This file defines the transform's member function (the same
// symbol: the executable's dynamic symbols come first in the lookup, and the library calls it through its PLT) to
// answer from a small table of each thread's last derivations, and on a miss to compute the same HMAC with
// OpenSSL's one-shot HMAC(). Input it was not written for (a key length outside 1..32, a failed HMAC) goes to the
// library's own definition. Keys leave the table when it wraps and are wiped when their thread ends.
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <dlfcn.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>

#include "session_key_cache.hpp"

namespace {

using Key = std::array<std::uint8_t, 32>;
using DeriveFn = void (*)(void*, Key*, bool, const Key*, const Key*, std::uint32_t, int);

// The mangled name of
//   void eprosima::fastrtps::rtps::security::AESGCMGMAC_Transform::compute_sessionkey(
//       std::array<uint8_t, 32>& session_key, bool receiver_specific, const std::array<uint8_t, 32>& master_key,
//       const std::array<uint8_t, 32>& master_salt, const uint32_t session_id, int key_len);
// (a non-virtual member: `this`, then the arguments, references as pointers).
#define HFV_DERIVE_SYMBOL \
  "_ZN8eprosima8fastrtps4rtps8security20AESGCMGMAC_Transform18compute_sessionkeyERSt5arrayIhLm32EEbRKS5_S8_ji"

std::atomic<std::uint64_t> derivations{0}, misses{0}, passed_on{0};

struct Entry {
  bool used = false, receiver_specific = false;
  int key_len = 0;
  std::uint32_t session_id = 0;
  Key master_key{}, master_salt{}, session_key{};
};

struct Table {
  static constexpr int kEntries = 16;  // a thread decodes for a few writers at a time, each in one session
  std::array<Entry, kEntries> entries;
  int next = 0;
  ~Table() { OPENSSL_cleanse(entries.data(), sizeof(Entry) * entries.size()); }
};
thread_local Table table;

DeriveFn LibraryDerive() {
  static const DeriveFn f = reinterpret_cast<DeriveFn>(dlsym(RTLD_NEXT, HFV_DERIVE_SYMBOL));
  return f;
}

bool Same(const Entry& e, bool receiver_specific, const Key& master_key, const Key& master_salt,
          std::uint32_t session_id, int key_len) {
  return e.used && e.receiver_specific == receiver_specific && e.key_len == key_len && e.session_id == session_id &&
         std::memcmp(e.master_key.data(), master_key.data(), static_cast<size_t>(key_len)) == 0 &&
         std::memcmp(e.master_salt.data(), master_salt.data(), static_cast<size_t>(key_len)) == 0;
}

// The library's derivation, computed directly: false if OpenSSL fails.
bool Compute(Key* session_key, bool receiver_specific, const Key& master_key, const Key& master_salt,
             std::uint32_t session_id, int key_len) {
  static constexpr char kSession[] = "SessionKey";           // 10 bytes, no terminator
  static constexpr char kReceiver[] = "SessionReceiverKey";  // 18
  std::uint8_t source[18 + 32 + 4];
  size_t n = 0;
  const char* label = receiver_specific ? kReceiver : kSession;
  const size_t label_len = receiver_specific ? sizeof kReceiver - 1 : sizeof kSession - 1;
  std::memcpy(source, label, label_len);
  n += label_len;
  std::memcpy(source + n, master_salt.data(), static_cast<size_t>(key_len));
  n += static_cast<size_t>(key_len);
  std::memcpy(source + n, &session_id, sizeof session_id);  // as the library copies it: host byte order
  n += sizeof session_id;
  session_key->fill(0);
  unsigned int out_len = 0;
  return HMAC(EVP_sha256(), master_key.data(), key_len, source, n, session_key->data(), &out_len) != nullptr &&
         out_len == session_key->size();
}

}  // namespace

extern "C" void HfvDeriveSessionKey(void* transform, Key* session_key, bool receiver_specific, const Key* master_key,
                                    const Key* master_salt, std::uint32_t session_id, int key_len)
    __asm__(HFV_DERIVE_SYMBOL);

extern "C" void HfvDeriveSessionKey(void* transform, Key* session_key, bool receiver_specific, const Key* master_key,
                                    const Key* master_salt, std::uint32_t session_id, int key_len) {
  derivations.fetch_add(1, std::memory_order_relaxed);
  auto pass_on = [&] {
    passed_on.fetch_add(1, std::memory_order_relaxed);
    if (DeriveFn f = LibraryDerive()) f(transform, session_key, receiver_specific, master_key, master_salt, session_id, key_len);
  };
  if (key_len < 1 || key_len > 32) {
    pass_on();
    return;
  }
  Table& t = table;
  for (const Entry& e : t.entries) {
    if (Same(e, receiver_specific, *master_key, *master_salt, session_id, key_len)) {
      *session_key = e.session_key;
      return;
    }
  }
  misses.fetch_add(1, std::memory_order_relaxed);
  if (!Compute(session_key, receiver_specific, *master_key, *master_salt, session_id, key_len)) {
    pass_on();
    return;
  }
  Entry& e = t.entries[t.next];
  t.next = (t.next + 1) % Table::kEntries;
  e.used = true;
  e.receiver_specific = receiver_specific;
  e.key_len = key_len;
  e.session_id = session_id;
  e.master_key = *master_key;
  e.master_salt = *master_salt;
  e.session_key = *session_key;
}

namespace hfv::services {

SessionKeyCacheCounts SessionKeyCacheCountsNow() {
  return SessionKeyCacheCounts{derivations.load(std::memory_order_relaxed), misses.load(std::memory_order_relaxed),
                               passed_on.load(std::memory_order_relaxed)};
}

const char* SessionKeyDerivationSymbol() { return HFV_DERIVE_SYMBOL; }

}  // namespace hfv::services
