# yaml-language-server: $schema=../dobc.schema.json
# The conic spiral on the nonlinear plant. The paper-sized cone (0.1 m + 0.05 m/s, radius 1 m
# at 18 s, 6 m/s^2 centripetal at the end) sags 0.55 m in z and tilts 0.6 rad; this one grows
# from 0.05 m at 0.01 m/s (0.23 m at 18 s), starts smoothly over 2 s, and uses the
# integrator x sinusoidal D for the same reason as spiral_nonlinear.yaml.
name: conic_nonlinear
description: Conic spiral, integrator x sinusoidal D, sinusoidal disturbance, nonlinear plant.
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.05  # [m]
  growth_rate: 0.01     # [m/s]
  angular_rate: 2.5     # [rad/s]
  ramp_time: 2.0        # [s]
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 1
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.0012}   # measured 0.0006697
    tail_rmse_xyz: {max: 0.00053}   # measured 0.0002863
    tail_max_xyz: {max: 0.00098}   # measured 0.0005829
    convergence_time: {max: 0.1}   # measured 0
