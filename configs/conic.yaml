# yaml-language-server: $schema=../dobc.schema.json
# The paper's main experiment (Fig. 3): conic spiral reference, sinusoidal disturbance model
# D(z^-1) = 1 - 2 cos(omega_d) z^-1 + z^-2 with omega_d = 0.05 rad/sample (2.5 rad/s at
# Ts = 0.02 s), sinusoidal input disturbance (eq. 27) on the roll and pitch torques, on the
# Jacobian-linearised plant the paper simulates. Everything not written here is the paper's
# preset (docs/paper-parameters.md): m = 0.5 kg, g = 9.80122, Q = I, R = I, 900 samples.
name: conic
description: Paper Fig. 3 - conic spiral, sinusoidal D, linear plant.
plant:
  model: linear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.1     # [m]
  growth_rate: 0.05       # [m/s]: radius 1.0 m at 18 s
  angular_rate: 2.5       # [rad/s] = omega_d / Ts
  climb_rate: 0.0
disturbance:
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]   # eps std per sample [N, N m, N m, N m]
  seed: 1
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.041}   # measured 0.02723
    tail_rmse_xyz: {max: 0.0091}   # measured 0.005945
    tail_max_xyz: {max: 0.016}   # measured 0.009953
    convergence_time: {max: 1.7}   # measured 1.06
