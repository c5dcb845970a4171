# The Section V QBot on a wireless link whose quality depends on where the robot is.
# An access point at the origin serves two loops on one 802.15.4-like channel (mac: wireless,
# unslotted CSMA/CA, ACK, 3 retries; docs/NETWORKS.md):
#   qbot  regulates to x_s = 3 m, driving away from the access point: its radio is at (x1, 0),
#         evaluated on each uplink sample. At a low transmit power (-25 dBm) in free space (a = 2)
#         and a noisy band (-72.5 dBm, a busy 2.4 GHz band) the SINR falls from +7.5 dB at 1 m to
#         -2 dB at 3 m: a frame's error probability per attempt rises from ~0 below 2 m to ~45 % at
#         3 m, and the retries then cost time, fill the radio's buffer (queue: 2) and lose frames;
#   near  a second robot regulating to 0.5 m, 0.2 m beside the access point's axis: on the same
#         air, its frames meet qbot's (CCAs that end together, and frames the CCA does not hear
#         once qbot is more than ~2.6 m from it, where it hears it below the -75 dBm threshold),
#         and near's frame, about 15 dB stronger at the access point, captures it: interference.
# Nothing is received beyond the sensitivity distance, 10^((-25 - 40 + 85) / 20) = 10 m; here the
# SINR ends the link well before it. Both directions of both loops are on the air; a downlink's
# radios are its uplink's the other way round. `ncs-sim scenarios/wireless_qbot.yaml --out DIR` or
# `tools/ncs run scenarios/wireless_qbot.yaml` (ncs-medium over DDS, equal to ncs-sim frame for
# frame); docs/NETWORKS.md has the figure (tools/wireless_figure.py).
name: wireless_qbot
description: the Section V QBot driving 3 m away from a wireless access point, a second loop beside the access point
dds:
  transport: loopback
clock:
  mode: lockstep
  period: 0.01
  duration: 30.0
recording:
  transient: 20.0
  lipschitz_region: 1.0
networks:
  air:
    mac: wireless
    profile: 802.15.4
    tx_power: -25.0
    path_loss_exponent: 2.0
    noise_floor: -72.5
    queue: 2               # each radio holds two frames: a newer sample waits behind at most one older
    seed: 26
loop_defaults:
  plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0], damping: v2, integrator: rk4, substeps: 10}
  uplink:
    quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}
  controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0]}
  downlink:
    quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.08}
    network: {medium: air}
loops:
  - name: qbot
    controller: {setpoint: 3.0}
    uplink:
      network: {medium: air, position_from: {x: "x1", y: "0"}, position_to: [0, 0]}
  - name: near
    controller: {setpoint: 0.5}
    uplink:
      network: {medium: air, position_from: {x: "x1", y: "0.2"}, position_to: [0, 0]}
