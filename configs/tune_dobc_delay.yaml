# yaml-language-server: $schema=../dobc.schema.json
# configs/tune_dobc_wind.yaml with the sensor latency and the rotors' lag drawn too: each
# realisation's measurements arrive 0-2 samples late (0-40 ms) and its rotor speeds follow
# their commands with a time constant of 0-30 ms. A second objective, the control effort
# (mean RMS thrust), asks for the Pareto front of tracking against effort (NSGA-II).
#
#   dobc tune configs/tune_dobc_delay.yaml         # results/tune_dobc_delay_tune/
name: tune_dobc_delay
description: DOBC tuned over wind, plant, sensor delay and motor lag; tracking vs effort.
controllers: [dobc, pid, lqr]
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
  sensor_delay: [0, 2]              # [samples]
  motor_time_constant: [0.0, 0.03]  # [s]
# `dobc check` flies the untuned scenario once (disturbance.seed 4 with its draws); bounds are
# 1.5 x the measured values + 1e-4 (experiments/calibrate_bounds.py's rule). The untuned DOBC
# diverges there (as in 100 of the 100 validation seeds).
expect:
  status: {dobc: diverged}
  pid:
    rmse_xyz: {max: 0.106}        # measured 0.0702
    tail_max_xyz: {max: 0.116}    # measured 0.0772
    tail_rmse_xyz: {max: 0.11}    # measured 0.0732
  lqr:
    rmse_xyz: {max: 7.1}          # measured 4.67
    tail_max_xyz: {max: 8.8}      # measured 5.82
    tail_rmse_xyz: {max: 8.4}     # measured 5.58
tune:
  controller: dobc
  parameters:
    - {path: controller.disturbance_model,
       choices: [integrator, integrator_sinusoidal, double_integrator]}
    - {path: controller.omega_d, low: 0.005, high: 0.5, log: true}
    - {path: design.Ro, low: 1.0e-4, high: 1.0e+6, log: true}
    - {path: design.Qo, low: 1.0e-3, high: 1.0e+3, log: true}
    - {path: design.Q, low: 0.1, high: 10.0, log: true}
    - {path: design.R, low: 0.1, high: 10.0, log: true}
  objective: {metric: tail_max_xyz, statistic: p95}
  second_objective: {metric: rms_u_T, statistic: mean}   # [N]
  constraints:
    divergence_rate: 0.25
  trials: 100
  seeds: 20
  validation_seeds: {start: 100000, count: 100}
  seed: 0
