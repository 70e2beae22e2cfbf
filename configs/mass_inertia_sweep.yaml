# yaml-language-server: $schema=../dobc.schema.json
# Robustness of the paper's conic experiment (configs/conic.yaml: Fig. 3, linear plant as the
# paper simulates it) to a mismatch between the true plant and the design model.
#
# What the paper claims (Ren, Wang & Guan 2024, "sensitivity analysis", Fig. 5): with the true
# mass 30 % below the design model's (0.35 kg instead of 0.5 kg, Fig. 5A) and with the moments of
# inertia 15 % below (0.85 x, Fig. 5B) the DOBC still tracks the conic spiral very well, "similar
# to its performance before the drop", settling onto the reference after about two sinusoidal
# cycles; and the tracking stays good as the mass rises gradually up to 1.5 kg (3 x nominal).
# The paper shows single flights only (y axis); this sweep maps the whole range:
#   true mass plant.mass 0.35 .. 1.5 kg (24 values, 0.05 kg steps; the design model keeps 0.5 kg)
#   x plant.inertia_scale 0.85 .. 1.15 (7 values, 0.05 steps; design inertia unchanged)
#   x 2 seeds of the input disturbance (disturbance.seed 1 and 2)  = 336 flights.
# A mass mismatch is a constant thrust disturbance (m_n - m) g for the observer; with the
# sinusoidal D of the paper (no integrator) it is not modelled exactly, so the z error grows with
# |m - m_n|: compare tail_max_xyz with the nominal conic bound (0.016 m).
#
#   dobc sweep configs/mass_inertia_sweep.yaml            # results/mass_inertia_sweep/
name: mass_inertia
description: Conic spiral (paper Fig. 3) under true mass 0.35-1.5 kg x inertia 0.85-1.15.
plant:
  model: linear
controller:
  disturbance_model: sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.1     # [m]
  growth_rate: 0.05       # [m/s]
  angular_rate: 2.5       # [rad/s]
  climb_rate: 0.0
disturbance:
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]   # eps std per sample [N, N m, N m, N m]
  seed: 1                 # base seed: the repetitions use 1 and 2
sweep:
  mode: grid
  parameters:
    - path: plant.mass                    # true mass [kg]
      range: {start: 0.35, stop: 1.5, num: 24}
    - path: plant.inertia_scale           # true inertia / design inertia [-]
      range: {start: 0.85, stop: 1.15, num: 7}
  seeds: 2
  metrics: [rmse_xyz, tail_max_xyz, tail_rmse_xyz]
# Bounds of the base flight (no sweep: the nominal plant, i.e. configs/conic.yaml), read by
# `dobc check` (1.5 x the measured value + 1e-4 m floor, as there); the sweep ignores them.
expect:
  dobc:
    rmse_xyz: {max: 0.041}   # measured 0.02723
    tail_rmse_xyz: {max: 0.0091}   # measured 0.005945
    tail_max_xyz: {max: 0.016}   # measured 0.009953
    convergence_time: {max: 1.7}   # measured 1.06
