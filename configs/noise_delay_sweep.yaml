# yaml-language-server: $schema=../dobc.schema.json
# Measurement noise x latency for the paper's DOBC on the nonlinear plant (the figure eight of
# configs/noise_delay.yaml, instantaneous motors so that the sensors are the only imperfection).
#   sensors.noise.position 0 .. 10 mm (yaw noise fixed at 2 mrad)
#   x sensors.delay 0, 1, 2 samples (0, 20, 40 ms)
#   x 10 realisations (disturbance.seed 0..9: each redraws the disturbance and the noise)
# = 180 flights of the DOBC (the sweep flies the first controller). Read the divergence rate
# and the tail error per grid point from summary.csv (README, "Sensors, actuators and heading").
#
#   dobc sweep configs/noise_delay_sweep.yaml            # results/noise_delay_sweep/
name: noise_delay_sweep
description: DOBC on the nonlinear figure eight under position noise x measurement delay.
plant:
  model: nonlinear
controllers: [dobc]
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: figure8
  size: [1.0, 0.6]
  period: 12.0
  ramp_time: 2.0
disturbance:
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 0
sensors:
  noise:
    position: 0.0005
    yaw: 0.002
sweep:
  mode: grid
  parameters:
    - path: sensors.noise.position        # [m], all three axes
      values: [0.0, 0.0005, 0.001, 0.002, 0.005, 0.01]
    - path: sensors.delay                 # [samples]
      values: [0, 1, 2]
  seeds: 10
  metrics: [tail_rmse_xyz, tail_max_xyz, rmse_xyz]
# Bounds of the base flight (0.5 mm noise, no delay, seed 0; 1.5 x measured + 1e-4 m floor,
# experiments/calibrate_bounds.py), read by `dobc check`; the sweep ignores them.
expect:
  dobc:
    rmse_xyz: {max: 0.015}   # measured 0.009808
    tail_rmse_xyz: {max: 0.0091}   # measured 0.005985
    tail_max_xyz: {max: 0.017}   # measured 0.01084
    convergence_time: {max: 0.1}   # measured 0
