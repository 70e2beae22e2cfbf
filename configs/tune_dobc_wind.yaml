# yaml-language-server: $schema=../dobc.schema.json
# "What is the best the DOBC can do in the wind?" configs/wind.yaml's scenario (nonlinear plant,
# spiral, Dryden turbulence with a mean wind), but over a DISTRIBUTION of plants and winds:
# every realisation draws its true mass, inertia and drag, its turbulence level W20 and its
# mean wind (speed and direction) from the ranges under `uncertainty` (the design stays the
# nominal one). optuna (TPE) searches the observer's disturbance model and frequency, the
# observer weights and the controller weights; each trial flies 20 realisations and must keep
# the Wilson 95 % upper bound of its divergence rate at most 0.25 (a trial that can no longer
# meet it stops early). The best trial and the untuned baselines of the DOBC (the paper's
# weights), the PID and the LQR are then flown on 100 seeds the search never saw.
#
#   dobc tune configs/tune_dobc_wind.yaml          # results/tune_dobc_wind_tune/
#   dobc run results/tune_dobc_wind_tune/best.yaml # reproduces the validation row
#
# The same budget (trials, seeds, uncertainty) for the PID: configs/tune_pid_wind.yaml.
# Measured results: docs/tune.md.
name: tune_dobc_wind
description: DOBC tuned over a wind and plant distribution, validated on 100 unseen seeds.
controllers: [dobc, pid, lqr]      # the untuned baselines flown on the validation seeds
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
  seed: 4                 # tuning seeds 4 .. 23
wind:
  enabled: true
  form: mil-f-8785c
  altitude: 10.0          # [m]
  w20: 3.0                # [m/s] (drawn per realisation, below)
  airspeed: 5.0           # [m/s]
  mean: [2.0, 0.0, 0.0]   # [m/s] (x and y drawn per realisation, below)
uncertainty:              # each realisation's plant and wind, drawn from its seed
  mass_scale: [0.8, 1.2]
  inertia_scale: [0.85, 1.15]
  drag_scale: [0.5, 1.5]
  wind_w20: [1.0, 6.0]          # [m/s] up to near the MIL "light" level (7.7 m/s)
  wind_mean_speed: [0.0, 3.0]   # [m/s], direction uniform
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
tune:
  controller: dobc
  parameters:
    - {path: controller.disturbance_model,
       choices: [integrator, integrator_sinusoidal, double_integrator]}
    - {path: controller.omega_d, low: 0.005, high: 0.5, log: true}   # [rad/sample]
    - {path: design.Ro, low: 1.0e-4, high: 1.0e+6, log: true}          # observer output weight
    - {path: design.Qo, low: 1.0e-3, high: 1.0e+3, log: true}          # observer state weight
    - {path: design.Q, low: 0.1, high: 10.0, log: true}               # controller state weight
    - {path: design.R, low: 0.1, high: 10.0, log: true}               # controller input weight
  objective: {metric: tail_max_xyz, statistic: p95}                   # [m]
  constraints:
    divergence_rate: 0.25   # Wilson upper bound over the 20 seeds (0 diverged: 0.161)
  trials: 100
  seeds: 20
  validation_seeds: {start: 100000, count: 100}
  sampler: tpe
  seed: 0
