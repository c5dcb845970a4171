// ncs-bridge: the QBot 2e (Kobuki base) in the loop in place of ncs-plant (plant_process: bridge).
#include "bridge/bridge_node.hpp"

int main(int argc, char** argv) { ncs::end_process(ncs::run_process("bridge", argc, argv, ncs::make_bridge_node)); }
