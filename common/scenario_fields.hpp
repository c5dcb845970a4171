// The reference of the scenario's fields, from the same field lists (Serialize) that decode and
// write them: one entry per key, with its default and its documentation line. `ncs-check --fields`
// prints it.
#pragma once

#include <string>
#include <vector>

namespace ncs {

struct ScenarioField {
  std::string path;          // "clock.period", "loops[].uplink.quantizer.delta"
  std::string default_yaml;  // the default as YAML (flow style); empty when it depends on other fields
  std::string doc;
};

std::vector<ScenarioField> scenario_fields();

}  // namespace ncs
