# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 4: conic spiral, sinusoidal disturbance, integrator D in the controller: the mismatch must make tracking fail.
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig4_conic_mismatch
description: "Fig. 4: conic spiral, sinusoidal disturbance, integrator D in the controller: the mismatch must make tracking fail."
plant:
  model: linear
controller:
  disturbance_model: integrator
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
    tail_max_y: {min: 0.44}   # measured 0.665
    tail_rmse_xyz: {min: 0.31}   # measured 0.4715
