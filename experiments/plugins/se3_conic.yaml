# yaml-language-server: $schema=../../dobc.schema.json
# The geometric SE(3) controller (built-in plug-in se3, dobc_cli/plugins/se3.py) beside DOBC
# and the PID on configs/conic_nonlinear.yaml's cone (docs/plugins.md has the measured table):
#   dobc run experiments/plugins/se3_conic.yaml --seeds 20
name: se3_conic
plant:
  model: nonlinear
controller:
  disturbance_model: integrator_sinusoidal
  omega_d: 0.05
trajectory:
  type: conic
  initial_radius: 0.05  # [m]
  growth_rate: 0.01     # [m/s]
  angular_rate: 2.5     # [rad/s]
  ramp_time: 2.0        # [s]
disturbance:
  model: sinusoidal
  intensity: [0.0, 1.0e-5, 1.0e-5, 0.0]
  seed: 1
controllers:
  - dobc
  - pid
  - plugin: se3
    name: se3
    params: {kx: 25.0, kv: 10.0, ki: 4.0, kR: 246.49, kW: 25.12}
