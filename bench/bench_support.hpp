// What every bench shares: the median wall time of a callable over repeated runs, and a
// sink the timed code writes to so that the compiler keeps it.
#pragma once

#include <algorithm>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <chrono>
#include <functional>
#include <vector>

namespace bench {

/// Median seconds of `f` over repetitions filling about `budget` seconds (at least
/// `min_reps`, at most `max_reps`).
inline double median_seconds(const std::function<void()>& f, double budget = 0.3, int min_reps = 5,
                             int max_reps = 100000) {
  std::vector<double> t;
  const auto begin = std::chrono::steady_clock::now();
  while (static_cast<int>(t.size()) < max_reps &&
         (static_cast<int>(t.size()) < min_reps || bayesid::seconds_since(begin) < budget)) {
    const auto s = std::chrono::steady_clock::now();
    f();
    t.push_back(bayesid::seconds_since(s));
  }
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  return t[t.size() / 2];
}

/// Written by timed code (`sink = sink + x`) so that its result is not optimised away.
inline volatile double sink = 0;

}  // namespace bench
