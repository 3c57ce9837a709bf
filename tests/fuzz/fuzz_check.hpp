// Shared by the libFuzzer targets of tests/fuzz and their replay tests.
#pragma once

#include <cstdio>
#include <cstdlib>

/// A property of a fuzz target: when it does not hold, prints where and aborts, which libFuzzer reports as a
/// crash (and saves the input) and which fails the replay test in the normal build.
#define HFV_FUZZ_CHECK(cond)                                                                    \
  do {                                                                                          \
    if (!(cond)) {                                                                              \
      std::fprintf(stderr, "%s:%d: fuzz property failed: %s\n", __FILE__, __LINE__, #cond);    \
      std::abort();                                                                             \
    }                                                                                           \
  } while (0)
