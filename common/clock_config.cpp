#include "common/clock_config.hpp"

#include <cctype>
#include <stdexcept>

namespace ncs {

std::string to_string(ClockMode m) { return m == ClockMode::Lockstep ? "lockstep" : "realtime"; }

ClockMode parse_clock_mode(const std::string& m) {
  if (m == "lockstep") return ClockMode::Lockstep;
  if (m == "realtime") return ClockMode::Realtime;
  throw std::invalid_argument("mode: expected lockstep or realtime, got '" + m + "'");
}

std::vector<int> ClockConfig::parse_cpus(const std::string& list) {
  std::vector<int> cpus;
  std::size_t i = 0;
  const auto number = [&](std::size_t& at) {
    std::size_t end = at;
    while (end < list.size() && std::isdigit(static_cast<unsigned char>(list[end]))) ++end;
    if (end == at || end - at > 4)
      throw std::invalid_argument("a CPU number expected at position " + std::to_string(at + 1));
    const int v = std::stoi(list.substr(at, end - at));
    at = end;
    return v;
  };
  while (i < list.size()) {
    const int a = number(i);
    int b = a;
    if (i < list.size() && list[i] == '-') {
      ++i;
      b = number(i);
      if (b < a) throw std::invalid_argument("a range goes up");
    }
    if (b >= 1024) throw std::invalid_argument("CPU numbers are below 1024");
    for (int c = a; c <= b; ++c) cpus.push_back(c);
    if (i < list.size()) {
      if (list[i] != ',') throw std::invalid_argument("',' or '-' expected at position " + std::to_string(i + 1));
      ++i;
      if (i == list.size()) throw std::invalid_argument("a CPU number expected after ','");
    }
  }
  return cpus;
}

}  // namespace ncs
