# yaml-language-server: $schema=../../../dobc.schema.json
# Fig. 5A: conic spiral with the true mass 30 % below the design mass.
# Nonlinear 6-DOF plant with the paper's D; the trajectory is sized so the nonlinear
# loop can fly it (a smooth start and a smaller radius: the paper-sized reference
# with an abrupt start tilts past 1.2 rad within 0.1 s, see ../README.md).
name: fig5a_mass_minus30_nonlinear
description: "Fig. 5A: conic spiral with the true mass 30 % below the design mass."
plant:
  model: nonlinear
  mass_scale: 0.7
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.05
  growth_rate: 0.01
  angular_rate: 2.5
  ramp_time: 2.0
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
    tail_max_y: {max: 0.0073}   # measured 0.004799
    convergence_time_y: {max: 3.6}   # measured 2.3
    tail_max_z: {min: 0.65}   # measured 0.9765
