# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 5B: conic spiral with the true inertia 15 % below the design inertia.
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig5b_inertia_minus15
description: "Fig. 5B: conic spiral with the true inertia 15 % below the design inertia."
plant:
  model: linear
  inertia_scale: 0.85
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
    tail_max_y: {max: 0.011}   # measured 0.006879
    convergence_time_y: {max: 3.7}   # measured 2.38
    tail_max_xyz: {max: 0.015}   # measured 0.009346
