// Heap allocations of a test binary, for the real-time checks ("allocates nothing"): linking hfv_alloc_count
// interposes malloc, calloc, realloc, memalign, aligned_alloc and posix_memalign for the whole process (operator
// new and Eigen's aligned allocation end in them), and counts the calls made while counting is on, from any
// thread. Tests only.
#pragma once

namespace hfv::testing {

/// Starts counting from zero.
void StartCountingAllocations();
/// Stops counting; returns the allocations since StartCountingAllocations().
long StopCountingAllocations();

}  // namespace hfv::testing
