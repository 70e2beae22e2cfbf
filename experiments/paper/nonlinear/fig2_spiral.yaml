# yaml-language-server: $schema=../../../dobc.schema.json
# Fig. 2: cylindrical spiral, sinusoidal D and sinusoidal disturbance.
# Nonlinear 6-DOF plant with the paper's D; the trajectory is sized so the nonlinear
# loop can fly it (a smooth start and a smaller radius: the paper-sized reference
# with an abrupt start tilts past 1.2 rad within 0.1 s, see ../README.md).
name: fig2_spiral_nonlinear
description: "Fig. 2: cylindrical spiral, sinusoidal D and sinusoidal disturbance."
plant:
  model: nonlinear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: spiral
  radius: 0.3
  angular_rate: 2.5
  ramp_time: 3.0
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
    rmse_xyz: {max: 0.084}   # measured 0.05562
    tail_max_xyz: {max: 0.095}   # measured 0.06267
    convergence_time_x: {max: 4.9}   # measured 3.14
    convergence_time_y: {max: 5.2}   # measured 3.4
