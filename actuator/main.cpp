// ncs-actuator: applies the downlink's u = Q2(v) to the plant (paper Fig. 1).
#include "actuator/actuator_node.hpp"

int main(int argc, char** argv) { ncs::end_process(ncs::run_process("actuator", argc, argv, ncs::make_actuator_node)); }
