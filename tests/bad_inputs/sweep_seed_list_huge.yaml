# expect: seeds must be a non-empty list of non-negative integers below 2^63
name: big
sweep:
  parameters:
    - {path: plant.mass_scale, values: [1.0]}
  seeds: [1, 9223372036854775808]
