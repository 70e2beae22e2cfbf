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
