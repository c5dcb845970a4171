# Section V (Case II set-up) with hysteresis quantizers instead of static logarithmic ones:
# same delta = 0.06 and y_min (0.04 on the states, 0.08 on the input), so the same sector
# bound and the same Theorem 1 numbers. The channels use send-on-change, so only output
# changes are transmitted. With `latch: true` (the default, docs/paper/quantizers.md) the quantizer keeps its
# output while the input stays inside that output's band; the literal direction-dependent
# table (latch: false) flips between the two outputs of a band whenever the sign of
# y_k - y_{k-1} changes and transmits far more (ncs-sim, 20 s: uplink 161 vs 197,
# downlink 117 vs 218 packets of 2001 samples).
# Literal table: --set loops.*.uplink.quantizer.latch=false --set loops.*.downlink.quantizer.latch=false
name: section5-hysteresis
description: Section V with latched hysteresis quantizers and send-on-change
dds:
  transport: loopback
clock:
  mode: lockstep
  period: 0.01
  duration: 20.0
recording:
  transient: 10.0
  lipschitz_region: 1.0
loops:
  - name: qbot
    plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0], damping: v2, integrator: rk4, substeps: 10}
    uplink:
      quantizer: {kind: hysteresis, delta: 0.06, y_min: 0.04, latch: true}
      network: {send_on_change: true}
    controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0], setpoint: 1.0}
    downlink:
      quantizer: {kind: hysteresis, delta: 0.06, y_min: 0.08, latch: true}
      network: {send_on_change: true}
