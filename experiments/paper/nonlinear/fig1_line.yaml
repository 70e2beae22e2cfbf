# yaml-language-server: $schema=../../../dobc.schema.json
# Fig. 1: straight line (steep slope), integrator D, random-walk disturbance.
# Nonlinear 6-DOF plant with the paper's D; the trajectory is sized so the nonlinear
# loop can fly it (a smooth start and a smaller radius: the paper-sized reference
# with an abrupt start tilts past 1.2 rad within 0.1 s, see ../README.md).
name: fig1_line_nonlinear
description: "Fig. 1: straight line (steep slope), integrator D, random-walk disturbance."
plant:
  model: nonlinear
controller:
  disturbance_model: integrator
  omega_d: 0.05
trajectory:
  type: line
  velocity: [0.1, 0.1, 0.3]
  ramp_time: 2.0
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
    rmse_xyz: {max: 0.086}   # measured 0.05705
    tail_max_xyz: {max: 0.013}   # measured 0.00837
    convergence_time: {max: 8.7}   # measured 5.68
