# yaml-language-server: $schema=../dobc.schema.json
# DOBC against the baselines a reader would pick instead -- a cascade PID and an LQR with a
# plain state observer (the same K, no disturbance model) -- under Dryden turbulence on the
# nonlinear plant. Every controller flies the identical disturbance and wind realisation.
# Wind: as wind.yaml but W20 = 5 m/s (moderate turbulence: sigma_w = 0.5 m/s,
# sigma_u = sigma_v = 0.94 m/s). Measured: the DOBC loop (high-gain observer, |K_ob| ~ 1e3
# with the integrator x sinusoidal D) tilts past 1.2 rad and diverges at t = 7.16 s on this
# realisation, while the PID and the LQR stay up. A divergence is a result: the expected
# statuses below make it a regression check.
name: wind_strong
description: "As wind.yaml with moderate turbulence (W20 = 5 m/s): the DOBC loop diverges."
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
  w20: 5.0            # [m/s]
  airspeed: 5.0       # [m/s]
  mean: [2.0, 0.0, 0.0]
# Bounds: the statuses (DOBC diverges; the baselines do not) and 1.5 x measured + 1e-4 m.
expect:
  pid:
    rmse_xyz: {max: 0.11}   # measured 0.06995
    tail_max_xyz: {max: 0.13}   # measured 0.08196
  lqr:
    rmse_xyz: {max: 3}   # measured 1.953
    tail_max_xyz: {max: 4}   # measured 2.66
  status: {dobc: diverged, pid: ok, lqr: ok}
