# Section V with a design that Theorem 1 certifies (docs/STUDIES.md, "Certified design"). As printed
# (delta = 0.06 on both quantizers) condition (49) fails: margin -0.443. `ncs-bounds
# scenarios/section5.yaml --solve delta` gives the largest certified delta1 = delta2, delta* = 0.0413
# (gains, y_min and Lipschitz constants as printed; L_phi = 2 from |x2| <= 1). This file takes
# delta = 0.02, about half of delta*: margin 0.478, ultimate bound ||z|| <= 1.214 after the transient
# (measured over DDS: max ||z|| = 0.111 after 10 s).
# Everything else is Section V Case II (section5.yaml).
name: section5-certified
description: Section V with logarithmic quantizers delta = 0.02, certified by Theorem 1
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
    plant:
      model: qbot
      theta: [0.1]
      x0: [0.0, 0.0]
      damping: v2
      integrator: rk4
      substeps: 10
    uplink:
      quantizer: {kind: logarithmic, delta: 0.02, y_min: 0.04}
    controller:
      c: [1.5, 0.9]
      gamma: 0.1
      L_theta: 0.2
      theta_hat0: [0.0]
      setpoint: 1.0
    downlink:
      quantizer: {kind: logarithmic, delta: 0.02, y_min: 0.08}
