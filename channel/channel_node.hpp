#pragma once
#include "common/dds_process.hpp"

namespace ncs {
// role "uplink": measurement -> measurement_q (Q1 per component); "downlink": command -> command_q (Q2).
std::unique_ptr<Node> make_channel_node(ProcessContext& ctx, const LoopConfig& loop);
}  // namespace ncs
