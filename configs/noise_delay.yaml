# yaml-language-server: $schema=../dobc.schema.json
# Does the paper's DOBC survive a real vehicle's sensing and actuation? The figure eight on the
# nonlinear plant with motion-capture-like measurements and lagging motors; DOBC against the
# full-state cascade PID and the LQR (DOBC's K without the disturbance model), all three on
# the identical disturbance and measurement-noise realisation.
#
#   sensors: position noise 0.5 mm and yaw noise 2 mrad per sample (a motion-capture system),
#            one sample (20 ms) of latency on x, y, z, psi; the PID also reads its onboard
#            states (velocity, roll/pitch, body rates) with IMU-like noise, not delayed.
#   motors:  rotor-speed time constant 30 ms (plant.motors).
#
# Result (README, "Sensors, actuators and heading"): the paper's DOBC diverges within ~1-2 s in
# every realisation (its phase margin at the plant input, 7.8 deg at 9.9 rad/s, is less than
# what one sample of delay (11 deg) or the 30 ms lag (17 deg) takes: either one alone already
# breaks it on this flight); the PID tracks to about a centimetre and the LQR stays stable
# with its usual ~1 m lag. Realisation k is the single run
#   dobc run configs/noise_delay.yaml --set seeds=null --set disturbance.seed=k
# (a new disturbance.seed redraws the input disturbance and the measurement noise).
name: noise_delay
description: Figure eight, nonlinear plant, mocap-like noise, 1-sample delay, 30 ms motors.
plant:
  model: nonlinear
  motors:
    time_constant: 0.03   # [s]
controllers: [dobc, pid, lqr]
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: figure8
  size: [1.0, 0.6]        # [m]
  period: 12.0            # [s]
  ramp_time: 2.0          # [s]
disturbance:
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 0               # realisation k: disturbance.seed = k (and its measurement noise)
seeds: 20               # every controller flies the same 20 realisations
sensors:
  noise:
    position: 0.0005      # [m] per axis
    yaw: 0.002            # [rad]
    velocity: 0.01        # [m/s]    (PID only)
    attitude: [0.002, 0.002]  # [rad] (PID only)
    rates: 0.005          # [rad/s]  (PID only)
  delay: 1                # [samples]
# Bounds from the statistics over the 20 seeds (experiments/calibrate_bounds.py: 1.5 x measured
# + 1e-4 m floor). The DOBC must keep diverging in at least 83 % of the realisations (the lower
# end of the Wilson 95 % interval of 20/20): a change that made it survive this would be news
# and should move this bound.
expect:
  dobc:
    divergence_rate: {min: 0.83}   # measured 20/20, 95 % interval [0.84, 1.00]
  pid:
    mean_rmse_xyz: {max: 0.029}   # measured 0.01903
    p95_tail_rmse_xyz: {max: 0.021}   # measured 0.01371
    p95_tail_max_xyz: {max: 0.033}   # measured 0.02181
  lqr:
    mean_rmse_xyz: {max: 1.4}   # measured 0.8768
    p95_tail_rmse_xyz: {max: 3}   # measured 1.943
    p95_tail_max_xyz: {max: 3.8}   # measured 2.533
