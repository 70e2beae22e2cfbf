# yaml-language-server: $schema=../dobc.schema.json
# Paper Fig. 2: cylindrical spiral at the disturbance model's frequency (2.5 rad/s), sinusoidal
# D in the observer and a sinusoidal input disturbance, on the linear plant. The reference in
# x and y is a pure sinusoid at omega_d, so the sinusoidal D makes it an exactly trackable
# signal: the error decays to the level the disturbance's innovation leaves.
name: spiral
description: Paper Fig. 2 - cylindrical spiral, sinusoidal D and disturbance, linear plant.
plant:
  model: linear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: spiral
  radius: 0.5             # [m]
  angular_rate: 2.5       # [rad/s]
  climb_rate: 0.0         # a climb is a ramp: the sinusoidal D cannot absorb its constant thrust
disturbance:
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 2
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.2}   # measured 0.1328
    tail_rmse_xyz: {max: 0.0075}   # measured 0.004885
    tail_max_xyz: {max: 0.015}   # measured 0.009484
    convergence_time: {max: 2.2}   # measured 1.4
