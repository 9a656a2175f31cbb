// How much of each property test to run. The sanitizer build (HEXREFINE_SANITIZE, about
// 20 times slower) runs every test on a twentieth of the seeds or a smaller input: its
// job is to find memory errors and undefined behaviour on every code path, which a few
// seeds reach; the Release run's full counts cover the random cases.
#pragma once

#include <algorithm>

#ifndef HEXREFINE_TEST_DIVISOR
#define HEXREFINE_TEST_DIVISOR 1
#endif

namespace hexrefine::testing {

inline constexpr int kTestDivisor = HEXREFINE_TEST_DIVISOR;
inline constexpr bool kReducedTests = kTestDivisor > 1;

// Hang guards (a bound on seconds that only a regression to quadratic time or a loop
// breaks) are set for optimised builds; Debug and sanitizer builds run several times slower.
#if defined(HEXREFINE_SANITIZED) || !defined(NDEBUG)
inline constexpr double kSlow = 10;
#else
inline constexpr double kSlow = 1;
#endif

// n seeds (or cases), divided in the sanitizer build, at least `least`.
inline int scaled(int n, int least = 1) { return std::max(least, n / kTestDivisor); }

}  // namespace hexrefine::testing
