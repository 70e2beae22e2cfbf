# yaml-language-server: $schema=../dobc.schema.json
# Which observer tuning survives the wind? configs/wind.yaml's DOBC (observer weights Qo = 1,
# Ro = 1: a high-gain observer, |K_ob| ~ 2e3) tracks to millimetres when it stays up but
# diverges in most realisations of the gusts. This sweep scales the observer's output weight
# Ro (4x4, times the identity) over 10 decades, 1e-4 .. 1e6, each flown over the same 20 seeds
# as wind.yaml (disturbance.seed 4 .. 23), mapping the DOBC's divergence rate and tail error.
# A larger Ro trusts the measurements less: a slower, lower-gain disturbance estimate (|K_ob| ~
# 130 at Ro = 1e4, ~ 34 at 1e6); below Ro ~ 1 |K_ob| saturates near 2.1e3.
#
#   dobc sweep configs/observer_tuning_sweep.yaml     # results/observer_tuning_sweep/
#
# Measured results: README, "Wind: DOBC against the baselines".
name: observer_tuning
description: The wind scenario (configs/wind.yaml) swept over the observer weight Ro x 20 seeds.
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
sweep:
  mode: grid
  parameters:
    - path: design.Ro                     # observer output weight (times the 4x4 identity) [-]
      values: [1.0e-4, 1.0e-3, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0, 1.0e+4, 1.0e+5, 1.0e+6]
  seeds: 20
  metrics: [tail_max_xyz, rmse_xyz, tail_rmse_xyz]
# Bounds of the base flight (no sweep: configs/wind.yaml's realisation disturbance.seed = 4, on
# which the DOBC stays up), read by `dobc check`; the sweep ignores them.
expect:
  dobc:
    rmse_xyz: {max: 0.0074}   # measured 0.004836
    tail_max_xyz: {max: 0.012}   # measured 0.007753
    tail_rmse_xyz: {max: 0.0048}   # measured 0.003102
