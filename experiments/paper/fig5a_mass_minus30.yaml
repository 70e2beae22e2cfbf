# yaml-language-server: $schema=../../dobc.schema.json
# Fig. 5A: conic spiral with the true mass 30 % below the design mass.
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig5a_mass_minus30
description: "Fig. 5A: conic spiral with the true mass 30 % below the design mass."
plant:
  model: linear
  mass_scale: 0.7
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
    tail_max_y: {max: 0.012}   # measured 0.007318
    convergence_time_y: {max: 1.7}   # measured 1.06
    tail_max_z: {min: 0.65}   # measured 0.9851
