// The command-line arguments the tools that read one scenario share (CLI11).
#pragma once

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace ncs {

// The scenario file (a positional argument) and its --set PATH=VALUE overrides.
struct ScenarioArgs {
  std::string file;
  std::vector<std::string> sets;
  void add_to(CLI::App& app) {
    app.add_option("scenario", file, "scenario YAML")->required();
    app.add_option("--set", sets, "override PATH=VALUE (repeatable)");
  }
};

// Parses argv: -1 to go on, else the exit code (after --help, or a usage error said on stderr).
inline int parse_args(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return -1;
}

}  // namespace ncs
