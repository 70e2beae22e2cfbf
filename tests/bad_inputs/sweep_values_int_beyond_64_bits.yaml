# expect: sweep.parameters.0.values: integers must lie in -2^63 .. 2^63 - 1
name: x
sweep:
  parameters:
    - {path: disturbance.intensity, values: [18446744073709551616]}
