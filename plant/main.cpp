// ncs-plant: integrates the loop's plant (eq. 7 or the QBot model (64)-(65)); the clock in lockstep mode.
#include "plant/plant_node.hpp"

int main(int argc, char** argv) { ncs::end_process(ncs::run_process("plant", argc, argv, ncs::make_plant_node)); }
