// Words of the errors a config check throws: a number as the user wrote it, and the one
// message form "FIELD: expected WHAT, got VALUE". Plain C++, no dependencies.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace ncs {

inline std::string field_num(double v, int precision = 15) {
  std::ostringstream os;
  os.precision(precision);
  os << v;
  return os.str();
}

[[noreturn]] inline void field_error(const std::string& field, const std::string& expected, const std::string& got) {
  throw std::invalid_argument(field + ": expected " + expected + ", got " + got);
}

}  // namespace ncs
