# yaml-language-server: $schema=../dobc.schema.json
# The cylindrical spiral on the nonlinear plant. Sized by experiment: at the paper-like 0.5 m
# radius and 2.5 rad/s the centripetal demand (3.1 m/s^2) tilts the vehicle by ~0.3-0.5 rad,
# and the tilted thrust loses a constant part of its vertical component, which the sinusoidal
# D cannot model: z sags by 0.17 m. Here: radius 0.3 m, a 3 s smooth start, and the
# integrator x sinusoidal D, which absorbs that constant (tail z error 0.3 mm instead of 28 mm).
name: spiral_nonlinear
description: Cylindrical spiral, integrator x sinusoidal D, sinusoidal disturbance, nonlinear.
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal
  omega_d: 0.05
trajectory:
  type: spiral
  radius: 0.3           # [m]
  angular_rate: 2.5     # [rad/s]
  ramp_time: 3.0        # [s]
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 2
# Bounds: 1.5 x the measured value + 1e-4 m (0.1 s) floor (experiments/calibrate_bounds.py; measured values beside each).
expect:
  dobc:
    rmse_xyz: {max: 0.0022}   # measured 0.001389
    tail_rmse_xyz: {max: 0.00054}   # measured 0.0002928
    tail_max_xyz: {max: 0.0011}   # measured 0.0006265
    convergence_time: {max: 0.1}   # measured 0
