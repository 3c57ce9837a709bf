// Replaces the global operator new / delete of a test binary to count allocations (force_test's hot-path check).
// Its own translation unit, so that no caller is inlined next to these definitions.
#include <atomic>
#include <cstdlib>
#include <new>

std::atomic<long> g_allocations{0};

void* operator new(std::size_t n) {
  g_allocations++;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
