# yaml-language-server: $schema=../../dobc.schema.json
# Sensitivity text: conic spiral with the true mass raised to 1.5 kg (design 0.5 kg).
# The paper's Jacobian-linearised plant and preset (docs/paper-parameters.md).
name: fig5c_mass_1p5kg
description: "Sensitivity text: conic spiral with the true mass raised to 1.5 kg (design 0.5 kg)."
plant:
  model: linear
  mass: 1.5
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
    tail_max_y: {max: 0.012}   # measured 0.007451
    convergence_time_y: {max: 2.5}   # measured 1.54
    tail_max_z: {min: 4.3}   # measured 6.592
