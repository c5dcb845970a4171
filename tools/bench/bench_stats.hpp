// Number formatting and latency statistics shared by the benchmark tools (JSON text).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "common/records.hpp"

namespace ncs::bench {

inline std::string num(double d) {
  if (std::isnan(d) || std::isinf(d)) return "null";
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", d);
  return b;
}

// {"count", "mean", "p50", "p90", "p99", "p999", "max", "min"} of values in microseconds.
inline std::string stats_json(const std::vector<double>& us) {
  double mean = 0;
  for (double x : us) mean += x;
  mean = us.empty() ? std::nan("") : mean / static_cast<double>(us.size());
  std::ostringstream o;
  o << "{\"count\": " << us.size() << ", \"mean\": " << num(mean) << ", \"p50\": " << num(percentile(us, 50))
    << ", \"p90\": " << num(percentile(us, 90)) << ", \"p99\": " << num(percentile(us, 99))
    << ", \"p999\": " << num(percentile(us, 99.9))
    << ", \"max\": " << num(us.empty() ? std::nan("") : *std::max_element(us.begin(), us.end()))
    << ", \"min\": " << num(us.empty() ? std::nan("") : *std::min_element(us.begin(), us.end())) << "}";
  return o.str();
}

}  // namespace ncs::bench
