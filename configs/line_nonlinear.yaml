# yaml-language-server: $schema=../dobc.schema.json
# Fig. 1's line on the full nonlinear 6-DOF plant (eqs. 8-11, RK4, 4 substeps per Ts).
# The paper's abrupt start flies here too (a 0.1 m/s line is gentle), but a 2 s smooth start
# keeps the first-second tilt at 0.05 rad instead of 0.1 rad, so the run stays in the
# small-angle regime the linear design assumes.
name: line_nonlinear
description: Straight line, integrator D, random-walk disturbance, nonlinear plant.
plant:
  model: nonlinear
  substeps: 4
controller:
  disturbance_model: integrator
trajectory:
  type: line
  velocity: [0.1, 0.1, 0.1]   # [m/s]
  ramp_time: 2.0              # [s]
disturbance:
  intensity: [5.0e-4, 2.0e-5, 2.0e-5, 2.0e-5]
  seed: 3
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.033}   # measured 0.02182
    tail_rmse_xyz: {max: 0.0086}   # measured 0.005638
    tail_max_xyz: {max: 0.013}   # measured 0.008372
    convergence_time: {max: 3.3}   # measured 2.1
