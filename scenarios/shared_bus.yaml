# Shared networks (docs/NETWORKS.md): six Section V loops (the QBot of section5.yaml, Case II quantizers) sampled at 100 Hz
# share one 125 kbit/s CAN-style bus (47 header bits per frame, priority arbitration: the lower
# value wins; copies of a loop keep the file's priority and the loop order breaks ties, as
# unique CAN identifiers would). Both directions of every loop use the bus.
# A period's cost per loop, frames = payload + 47 bits:
#   logarithmic (Case II): uplink ~13 payload bits, downlink ~2.5: ~110 bits, six loops ~53 % of the bus;
#   none (raw doubles): (128 + 47) + (64 + 47) = 286 bits, six loops ~137 %: the queue (16 frames)
#   fills and frames drop.
# `tools/ncs compare scenarios/shared_bus.yaml` runs the three quantizers; docs/NETWORKS.md has the
# figures and the sweep over the number of loops (tools/ncslib/media.py).
name: shared_bus
description: six Section V loops on one 125 kbit/s priority bus at 100 Hz (quantizers turn bits into time)
dds:
  transport: loopback
clock:
  mode: lockstep
  period: 0.01
  duration: 20.0
recording:
  transient: 10.0
  lipschitz_region: 1.0
networks:
  bus:
    mac: priority
    bit_rate: 125000
    overhead_bits: 47
    queue: 16
loop_defaults:
  plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0], damping: v2, integrator: rk4, substeps: 10}
  uplink:
    quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}
    network: {medium: bus, priority: 1}
  controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0], setpoint: 1.0}
  downlink:
    quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.08}
    network: {medium: bus, priority: 0}
loops:
  - name: qbot
    replicate: 6
variants:
  - name: logarithmic
    set: []
  - name: uniform
    set: [loops.*.uplink.quantizer.kind=uniform, loops.*.uplink.quantizer.step=0.005,
          loops.*.downlink.quantizer.kind=uniform, loops.*.downlink.quantizer.step=0.01]
  - name: none
    set: [loops.*.uplink.quantizer.kind=none, loops.*.downlink.quantizer.kind=none]
