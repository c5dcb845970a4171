// ncs-medium: one shared network medium of the scenario's `networks:` (docs/NETWORKS.md), a
// process between the channel processes of every loop attached to it: --medium NAME.
#include "channel/medium_node.hpp"

int main(int argc, char** argv) {
  ncs::end_process(ncs::run_process("medium", argc, argv, ncs::medium_node_factory()));
}
