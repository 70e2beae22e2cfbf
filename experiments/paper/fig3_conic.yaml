# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 3: conic spiral, sinusoidal D and disturbance (3-D).
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig3_conic
description: "Fig. 3: conic spiral, sinusoidal D and disturbance (3-D)."
plant:
  model: linear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.1
  growth_rate: 0.05
  angular_rate: 2.5
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 1
metrics:
  convergence_band: 0.01   # [m]: 'approaches the reference'
# Bounds: max = 1.5 x measured + 1e-4 m (0.1 s); min = measured / 1.5
# (experiments/calibrate_bounds.py).
expect:
  dobc:
    rmse_xyz: {max: 0.041}   # measured 0.02723
    tail_max_xyz: {max: 0.016}   # measured 0.009953
    convergence_time_y: {max: 1.7}   # measured 1.04
