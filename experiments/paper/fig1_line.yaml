# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 1: straight line (steep slope), integrator D, random-walk disturbance.
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig1_line
description: "Fig. 1: straight line (steep slope), integrator D, random-walk disturbance."
plant:
  model: linear
controller:
  disturbance_model: integrator
  omega_d: 0.05
trajectory:
  type: line
  velocity: [0.1, 0.1, 0.3]   # a steep slope, as Fig. 1's title says
disturbance:
  model: integrator
  intensity: [5.0e-4, 2.0e-5, 2.0e-5, 2.0e-5]
  seed: 3
metrics:
  convergence_band: 0.01   # [m]: 'approaches the reference'
# Bounds: max = 1.5 x measured + 1e-4 m (0.1 s); min = measured / 1.5
# (experiments/calibrate_bounds.py).
expect:
  dobc:
    rmse_xyz: {max: 0.06}   # measured 0.03974
    tail_max_xyz: {max: 0.013}   # measured 0.008379
    convergence_time: {max: 8.1}   # measured 5.3
