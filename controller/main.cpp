// ncs-controller: the adaptive backstepping controller of Fig. 1 on quantized states.
#include "controller/controller_node.hpp"

int main(int argc, char** argv) {
  ncs::end_process(ncs::run_process("controller", argc, argv, ncs::make_controller_node));
}
