// ncs-sensor: samples the plant state and publishes the measurement (paper Fig. 1).
#include "sensor/sensor_node.hpp"

int main(int argc, char** argv) { ncs::end_process(ncs::run_process("sensor", argc, argv, ncs::make_sensor_node)); }
