#pragma once
#include "common/dds_process.hpp"

namespace ncs {
// ncs-medium --medium NAME: one node per loop with a channel on the medium, all sharing the
// medium's schedule (channel/medium.hpp; docs/NETWORKS.md).
NodeFactory medium_node_factory();
}  // namespace ncs
