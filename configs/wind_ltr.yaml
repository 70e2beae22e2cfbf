# yaml-language-server: $schema=../dobc.schema.json
# configs/wind.yaml's wind with a DOBC that survives it: the same K, the same D (integrator x
# sinusoidal), the observer designed with loop-transfer recovery at the plant input,
# Qo = I + q Bbar Bbar^T with q = 1e6 (docs/design-space.md). The paper's design (q = 0) has a
# disk margin of 0.077 at the plant input and diverges in 70/100 seeds here; this one has 0.229
# and a static-tilt limit of 0.407 rad (the flight needs 0.289). The paper reports no wind
# experiment: this scenario is ours.
# Measured over 100 seeds (docs/wind.md; dobc run configs/wind_ltr.yaml --seeds 100):
# DOBC 0/100 diverged (Wilson 95 % [0 %, 4 %]), p50 tail_max_xyz 4.1 mm, p50 tail_rmse_xyz
# 1.9 mm; LQI 0/100, p50 tail_rmse_xyz 0.128 m.
name: wind_ltr
description: DOBC with a loop-transfer-recovery observer vs LQI, Dryden wind, nonlinear plant.
controllers: [dobc, lqi]
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal   # the mean wind is a constant force
  omega_d: 0.05
  observer:
    ltr: 1.0e+6        # Qo + 1e6 Bbar Bbar^T
trajectory:
  type: spiral
  radius: 0.3
  angular_rate: 2.5
  ramp_time: 3.0
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 4
seeds: 20
wind:
  enabled: true
  form: mil-f-8785c
  altitude: 10.0      # [m]
  w20: 3.0            # [m/s]
  airspeed: 5.0       # [m/s]
  mean: [2.0, 0.0, 0.0]
# Bounds from the statistics over the 20 seeds (experiments/calibrate_bounds.py): 1.5 x measured
# + 1e-4 m on statistics of the flights that did not diverge; no controller may diverge.
expect:
  dobc:
    mean_rmse_xyz: {max: 0.005}   # measured 0.003216
    p95_tail_rmse_xyz: {max: 0.0035}   # measured 0.002259
    p95_tail_max_xyz: {max: 0.0075}   # measured 0.004874
  lqi:
    mean_rmse_xyz: {max: 0.18}   # measured 0.1167
    p95_tail_rmse_xyz: {max: 0.24}   # measured 0.1561
    p95_tail_max_xyz: {max: 0.34}   # measured 0.2257
