# yaml-language-server: $schema=../dobc.schema.json
# DOBC against the baselines a reader would pick instead -- a cascade PID and an LQR with a
# plain state observer (the same K, no disturbance model) -- under Dryden turbulence on the
# nonlinear plant. Every controller flies the identical disturbance and wind realisation.
# Wind: MIL-F-8785C low-altitude model at h = 10 m with W20 = 3 m/s (light turbulence:
# sigma_w = 0.3 m/s, sigma_u = sigma_v = 0.57 m/s), airspeed 5 m/s, plus a 2 m/s mean wind
# along x. The gusts act through drag on the air-relative velocity.
name: wind
description: DOBC vs PID vs LQR, Dryden wind, nonlinear plant, spiral.
controllers: [dobc, pid, lqr]
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal   # the mean wind is a constant force
  omega_d: 0.05
trajectory:
  type: spiral
  radius: 0.3
  angular_rate: 2.5
  ramp_time: 3.0
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 4
wind:
  enabled: true
  form: mil-f-8785c
  altitude: 10.0      # [m]
  w20: 3.0            # [m/s]
  airspeed: 5.0       # [m/s]
  mean: [2.0, 0.0, 0.0]
# Bounds: 1.5 x measured + 1e-4 m floor (experiments/calibrate_bounds.py), per controller.
expect:
  dobc:
    rmse_xyz: {max: 0.0074}   # measured 0.004836
    tail_max_xyz: {max: 0.012}   # measured 0.007753
    tail_rmse_xyz: {max: 0.0048}   # measured 0.003102
  pid:
    rmse_xyz: {max: 0.11}   # measured 0.07002
    tail_max_xyz: {max: 0.12}   # measured 0.07916
    tail_rmse_xyz: {max: 0.12}   # measured 0.07351
  lqr:
    rmse_xyz: {max: 3}   # measured 1.943
    tail_max_xyz: {max: 4}   # measured 2.635
    tail_rmse_xyz: {max: 3.6}   # measured 2.34
