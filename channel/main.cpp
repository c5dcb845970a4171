// ncs-channel: one network channel of Fig. 1, run as --role uplink (x -> Q1(x)) or --role downlink (v -> Q2(v)).
#include "channel/channel_node.hpp"

int main(int argc, char** argv) {
  ncs::ProcessTraits traits;
  traits.roles = {"uplink", "downlink"};
  ncs::end_process(ncs::run_process("channel", argc, argv, ncs::make_channel_node, traits));
}
