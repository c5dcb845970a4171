// Scenario files for tests: written into a folder of the system's temporary directory that is
// named after the test binary's purpose and pid (several test binaries may run at once).
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace ncs::testing {

// Writes text to <tmp>/ncs-test-<purpose>-<pid>/<name>; returns the path.
inline std::string write_test_file(const std::string& purpose, const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / ("ncs-test-" + purpose + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::ofstream(p) << text;
  return p.string();
}

}  // namespace ncs::testing
