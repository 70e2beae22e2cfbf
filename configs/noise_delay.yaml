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
# Result (README, "Sensors and actuators"): the paper's DOBC diverges within ~1-2 s in every
# realisation (its observer gains, ~1e3 with the sinusoidal D, leave no margin for the delay
# and the lag: either one alone already breaks it on this flight); the PID tracks to about a
# centimetre and the LQR stays stable with its usual ~0.5 m lag. Fly several realisations with
#   for k in $(seq 0 19); do dobc run configs/noise_delay.yaml --set disturbance.seed=$k; done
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
  seed: 0
sensors:
  noise:
    position: 0.0005      # [m] per axis
    yaw: 0.002            # [rad]
    velocity: 0.01        # [m/s]    (PID only)
    attitude: [0.002, 0.002]  # [rad] (PID only)
    rates: 0.005          # [rad/s]  (PID only)
  delay: 1                # [samples]
# Bounds of this flight (seed 0; 1.5 x measured + 1e-4 m floor, experiments/calibrate_bounds.py),
# read by `dobc check`: the DOBC's divergence is the expected result.
expect:
  status:
    dobc: diverged
  pid:
    rmse_xyz: {max: 0.029}   # measured 0.01896
    tail_rmse_xyz: {max: 0.021}   # measured 0.01353
    tail_max_xyz: {max: 0.03}   # measured 0.0199
  lqr:
    tail_max_xyz: {max: 1.3}   # measured 0.8592
