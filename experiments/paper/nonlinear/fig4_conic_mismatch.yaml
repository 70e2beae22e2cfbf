# yaml-language-server: $schema=../../../dobc.schema.json
# Fig. 4: conic spiral, sinusoidal disturbance, integrator D in the controller: the mismatch must make tracking fail.
# Nonlinear 6-DOF plant with the paper's D; the trajectory is sized so the nonlinear
# loop can fly it (a smooth start and a smaller radius: the paper-sized reference
# with an abrupt start tilts past 1.2 rad within 0.1 s, see ../README.md).
name: fig4_conic_mismatch_nonlinear
description: "Fig. 4: conic spiral, sinusoidal disturbance, integrator D in the controller: the mismatch must make tracking fail."
plant:
  model: nonlinear
controller:
  disturbance_model: integrator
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
    tail_max_y: {min: 0.13}   # measured 0.2022
    tail_rmse_xyz: {min: 0.085}   # measured 0.1281
