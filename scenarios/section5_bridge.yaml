# Paper Section V as the paper ran it: hardware in the loop with the QBot 2e (Kobuki base).
# ncs-bridge replaces ncs-plant (plant_process: bridge): it integrates the virtual velocity
# dynamics (65) v' = -theta v^2 + u on the computer, commands the base that velocity with
# omega = 0 (radius 0) after every feedback packet (50 Hz), and measures x with the wheel
# odometry (docs/paper/errata.md, "hardware in the loop"). State on the wire: x = [x_odometry, v_virtual].
#
# Default: a simulated base (ncs-kobuki-sim on a pty, started by the launcher; its received
# commands are logged to <out>/qbot_kobuki_commands.csv). The real robot, by one override:
#   tools/ncs run scenarios/section5_bridge.yaml --set loops.qbot.bridge.device=/dev/kobuki
# Case I (this file): no quantization. Case II (log quantizers): the variant `case2`
#   tools/ncs compare scenarios/section5_bridge.yaml        (runs both variants)
#   tools/ncs run scenarios/section5_bridge.yaml --set loops.qbot.uplink.quantizer.kind=logarithmic \
#     --set loops.qbot.uplink.quantizer.delta=0.06 --set loops.qbot.uplink.quantizer.y_min=0.04 \
#     --set loops.qbot.downlink.quantizer.kind=logarithmic --set loops.qbot.downlink.quantizer.delta=0.06 \
#     --set loops.qbot.downlink.quantizer.y_min=0.08
name: section5-bridge
description: Section V, Case I - QBot 2e hardware in the loop through ncs-bridge (simulated base by default)
dds:
  transport: loopback
clock:
  mode: realtime        # the bridge refuses lockstep: a real base cannot be stepped
  period: 0.02          # 50 Hz, the base's feedback rate (0.01 also works: x is then held between packets)
  duration: 12.0
  realtime_step: 0.001  # integration step of the virtual velocity dynamics
recording:
  transient: 8.0
  lipschitz_region: 1.0
loops:
  - name: qbot
    plant_process: bridge
    plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0], damping: v2, integrator: rk4, substeps: 10}
    uplink:
      quantizer: {kind: none}
    controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0], setpoint: 1.0}
    downlink:
      quantizer: {kind: none}
    actuator: {timeout: 0.1, safe_input: 0.0}
    bridge:
      device: sim           # or /dev/kobuki (the QBot 2e base's USB serial line)
      watchdog: 0.2         # [s] zero speed when no fresh input (controller chain dead)
      # Limits. In the pure simulation the design peaks at |v| = 0.66 m/s and |v'| = 2.35 m/s^2
      # (Case I, from rest to x_s = 1 m). In the loop the base accelerates at most 0.5 m/s^2 (the
      # simulator's wheel model, as kobuki_core's limiter), so the measured x lags the virtual
      # position, the controller asks for more and v reaches about 0.8 m/s: the command is clamped
      # at the Kobuki's 0.7 m/s for about 1 s. max_accel is above the design's 2.35 m/s^2, so apart
      # from that clamp the base is commanded v itself (it still ramps a restart after a watchdog
      # trip). Lower both to protect a robot in a small room (x then lags and overshoots more).
      max_speed: 0.7        # [m/s] Kobuki maximum
      max_accel: 3.0        # [m/s^2]
      connect_timeout: 2.0  # [s] refuse to run if the base does not answer
      position_source: odometry
variants:
  - name: case1
    set: []
  - name: case2
    set:
      - loops.qbot.uplink.quantizer.kind=logarithmic
      - loops.qbot.uplink.quantizer.delta=0.06
      - loops.qbot.uplink.quantizer.y_min=0.04
      - loops.qbot.downlink.quantizer.kind=logarithmic
      - loops.qbot.downlink.quantizer.delta=0.06
      - loops.qbot.downlink.quantizer.y_min=0.08
