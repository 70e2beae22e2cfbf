# yaml-language-server: $schema=../dobc.schema.json
# The LQI (LQR with integral action on the tracking error, the observer without a disturbance
# model) with the same budget as configs/tune_dobc_wind.yaml: the same scenario, the same
# plant and wind distribution, the same 100 trials of 20 realisations, the same divergence cap,
# judged on the same 100 unseen seeds. optuna (TPE) searches its state, integral and input
# weights (the state weight scaled from its default, 1e5 on x, y, z and 1 elsewhere).
#
#   dobc tune configs/tune_lqi_wind.yaml           # results/tune_lqi_wind_tune/
#
# Measured results: docs/tune.md.
name: tune_lqi_wind
description: LQI tuned over the wind and plant distribution of tune_dobc_wind.
controllers: [dobc, pid, lqr, lqi]
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal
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
  altitude: 10.0
  w20: 3.0
  airspeed: 5.0
  mean: [2.0, 0.0, 0.0]
uncertainty:
  mass_scale: [0.8, 1.2]
  inertia_scale: [0.85, 1.15]
  drag_scale: [0.5, 1.5]
  wind_w20: [1.0, 6.0]
  wind_mean_speed: [0.0, 3.0]
# `dobc check` flies the untuned scenario once (disturbance.seed 4 with its draws); bounds are
# 1.5 x the measured values + 1e-4 (experiments/calibrate_bounds.py's rule).
expect:
  dobc:
    rmse_xyz: {max: 0.0079}       # measured 0.00516
    tail_max_xyz: {max: 0.0115}   # measured 0.00755
    tail_rmse_xyz: {max: 0.0049}  # measured 0.00318
  pid:
    rmse_xyz: {max: 0.106}        # measured 0.0702
    tail_max_xyz: {max: 0.116}    # measured 0.0772
    tail_rmse_xyz: {max: 0.11}    # measured 0.0732
  lqr:
    rmse_xyz: {max: 6.7}          # measured 4.44
    tail_max_xyz: {max: 8.3}      # measured 5.50
    tail_rmse_xyz: {max: 7.9}     # measured 5.27
  lqi:
    rmse_xyz: {max: 0.26}         # measured 0.168
    tail_max_xyz: {max: 0.33}     # measured 0.217
    tail_rmse_xyz: {max: 0.25}    # measured 0.162
tune:
  controller: lqi
  parameters:
    - {path: lqi.Q, low: 0.01, high: 100.0, log: true, scale: true}   # x the default weights
    - {path: lqi.Qi, low: 1.0, high: 1.0e+5, log: true}                 # [1/s^2]
    - {path: lqi.R, low: 0.01, high: 100.0, log: true}
  objective: {metric: tail_max_xyz, statistic: p95}
  constraints:
    divergence_rate: 0.25
  trials: 100
  seeds: 20
  validation_seeds: {start: 100000, count: 100}
  sampler: tpe
  seed: 0
