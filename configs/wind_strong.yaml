# yaml-language-server: $schema=../dobc.schema.json
# As wind.yaml with stronger turbulence: W20 = 5 m/s (sigma_w = 0.5 m/s, sigma_u = sigma_v =
# 0.94 m/s; still below the standard's "light" level, W20 = 7.72 m/s), 20 realisations. The paper
# reports no wind experiment: this scenario is ours. Measured over 100 seeds (docs/wind.md;
# dobc run configs/wind_strong.yaml --seeds 100 --set 'controllers=[dobc,pid,lqr,lqi]'): the
# paper's DOBC design diverges in 96/100 (Wilson 95 % [90 %, 98 %]); PID, LQR (no integral
# action) and LQI in 0/100 each ([0 %, 4 %]); p50 tail_rmse_xyz LQR 2.73 m, LQI 0.129 m. With
# controller.observer.ltr: 1e6 the DOBC diverges in 0/100 ([0 %, 4 %], p50 tail_max_xyz 6.7 mm).
# A divergence is a result: the divergence_rate bound below makes it a regression check.
name: wind_strong
description: "As wind.yaml with W20 = 5 m/s: the DOBC loop diverges in most realisations."
controllers: [dobc, pid, lqr]   # lqr: no integral action (add lqi for the fair one)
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
  w20: 5.0            # [m/s]
  airspeed: 5.0       # [m/s]
  mean: [2.0, 0.0, 0.0]
# Bounds from the statistics over the 20 seeds (experiments/calibrate_bounds.py), as in
# wind.yaml. The DOBC must keep diverging in at least 76 % of the realisations (the lower end of
# its interval; an upper bound would be 1, no gate): a change that made it survive would be
# news and should move this bound. Its statistics are over the one flight that stays up.
expect:
  dobc:
    divergence_rate: {min: 0.76}   # measured 19/20, 95 % interval [0.76, 0.99]
    mean_rmse_xyz: {max: 0.0084}   # measured 0.00547
    p95_tail_rmse_xyz: {max: 0.0076}   # measured 0.004959
    p95_tail_max_xyz: {max: 0.019}   # measured 0.01251
  pid:
    mean_rmse_xyz: {max: 0.11}   # measured 0.07067
    p95_tail_rmse_xyz: {max: 0.12}   # measured 0.07502
    p95_tail_max_xyz: {max: 0.14}   # measured 0.08663
  lqr:
    mean_rmse_xyz: {max: 3.3}   # measured 2.164
    p95_tail_rmse_xyz: {max: 6.1}   # measured 4.022
    p95_tail_max_xyz: {max: 7.2}   # measured 4.793
