# yaml-language-server: $schema=../../dobc.schema.json
# The trivial plug-in beside DOBC: hover thrust only, on the hover reference.
#   dobc run experiments/plugins/trivial.yaml --allow-plugins
name: plugin_trivial
plant:
  model: nonlinear
trajectory:
  type: hover
controllers:
  - dobc
  - {plugin: "hover_thrust.py:HoverThrust", name: hover_thrust}
# No input disturbance: hover is then an equilibrium, and the open-loop hover thrust stays
# there (with the default disturbance it drifts off and diverges, as it should).
disturbance:
  intensity: [0.0, 0.0, 0.0, 0.0]
