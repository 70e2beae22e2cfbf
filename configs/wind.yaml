# yaml-language-server: $schema=../dobc.schema.json
# DOBC against the baselines a reader would pick instead -- a cascade PID, an LQR with a plain
# state observer (the same K, no disturbance model, NO integral action) and an LQI (LQR with
# integral action on the x, y, z, psi error: the fair state-feedback baseline) -- under Dryden
# turbulence on the nonlinear plant, over 20 realisations of the disturbance and the gusts;
# every controller flies the same 20. The paper reports no wind experiment (it gives no sigma, L,
# V, altitude, nor how gusts enter): this scenario is ours. Wind: MIL-F-8785C low-altitude model
# at h = 10 m with W20 = 3 m/s (sigma_w = 0.3 m/s, sigma_u = sigma_v = 0.57 m/s; well below the
# standard's "light" level, W20 = 15 kt = 7.72 m/s, wind.severity: light), airspeed 5 m/s, plus a
# 2 m/s mean wind along x (so the turbulence axes u, v, w are world x, y, z). The gusts act
# through drag on the air-relative velocity.
# Measured over 100 seeds (docs/wind.md; dobc run configs/wind.yaml --seeds 100 --set
# 'controllers=[dobc,pid,lqr,lqi]'): the paper's DOBC design diverges in 70/100 (Wilson 95 %
# [60 %, 78 %]); PID, LQR and LQI in 0/100 each ([0 %, 4 %]: zero seen, not "never"). Tail error
# p50 tail_rmse_xyz: LQR 2.65 m, LQI 0.128 m, PID 0.074 m, surviving DOBC flights 4.6 mm. The
# advisor warns before flying (tilt-unstable: stable up to 0.167 rad, the flight needs 0.289).
# The same wind with a recovered observer (controller.observer.ltr: 1e6): configs/wind_ltr.yaml.
name: wind
description: DOBC vs PID vs LQR (no integral action), Dryden wind, nonlinear plant, spiral.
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
  seed: 4               # realisation k: disturbance.seed = 4 + k (and the gusts')
seeds: 20               # every controller flies the same 20 realisations
wind:
  enabled: true
  form: mil-f-8785c
  altitude: 10.0      # [m]
  w20: 3.0            # [m/s]
  airspeed: 5.0       # [m/s]
  mean: [2.0, 0.0, 0.0]
# Bounds from the statistics over the 20 seeds (experiments/calibrate_bounds.py): 1.5 x measured
# + 1e-4 m on statistics of the flights that did not diverge; the DOBC's divergence rate at most
# the upper end of its Wilson 95 % interval. The baselines must not diverge in any realisation.
expect:
  dobc:
    divergence_rate: {max: 0.89}   # measured 15/20, 95 % interval [0.53, 0.89]
    mean_rmse_xyz: {max: 0.0071}   # measured 0.004667
    p95_tail_rmse_xyz: {max: 0.0071}   # measured 0.004606
    p95_tail_max_xyz: {max: 0.02}   # measured 0.01275
  pid:
    mean_rmse_xyz: {max: 0.11}   # measured 0.0704
    p95_tail_rmse_xyz: {max: 0.12}   # measured 0.07467
    p95_tail_max_xyz: {max: 0.13}   # measured 0.08138
  lqr:
    mean_rmse_xyz: {max: 3.3}   # measured 2.141
    p95_tail_rmse_xyz: {max: 6.1}   # measured 4.014
    p95_tail_max_xyz: {max: 7}   # measured 4.652
