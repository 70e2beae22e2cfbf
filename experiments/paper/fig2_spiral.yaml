# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 2: cylindrical spiral, sinusoidal D and sinusoidal disturbance.
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig2_spiral
description: "Fig. 2: cylindrical spiral, sinusoidal D and sinusoidal disturbance."
plant:
  model: linear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: spiral
  radius: 0.5
  angular_rate: 2.5
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 2
metrics:
  convergence_band: 0.01   # [m]: 'approaches the reference'
# Bounds: max = 1.5 x measured + 1e-4 m (0.1 s); min = measured / 1.5
# (experiments/calibrate_bounds.py).
expect:
  dobc:
    rmse_xyz: {max: 0.2}   # measured 0.1328
    tail_max_xyz: {max: 0.015}   # measured 0.009484
    convergence_time_y: {max: 3}   # measured 1.92
