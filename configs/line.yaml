# yaml-language-server: $schema=../dobc.schema.json
# Paper Fig. 1: straight line, integrator D(z^-1) = 1 - z^-1, random-walk input disturbance
# (the same integrator polynomial generates it) on every input channel, linear plant.
name: line
description: Paper Fig. 1 - straight line, integrator D, random-walk disturbance, linear plant.
plant:
  model: linear
controller:
  disturbance_model: integrator
trajectory:
  type: line
  start: [0.0, 0.0, 0.0]
  velocity: [0.1, 0.1, 0.1]   # [m/s]
disturbance:
  intensity: [5.0e-4, 2.0e-5, 2.0e-5, 2.0e-5]   # random-walk steps [N, N m, N m, N m]
  seed: 3
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.024}   # measured 0.01549
    tail_rmse_xyz: {max: 0.0086}   # measured 0.005638
    tail_max_xyz: {max: 0.013}   # measured 0.00838
    convergence_time: {max: 1.8}   # measured 1.1
