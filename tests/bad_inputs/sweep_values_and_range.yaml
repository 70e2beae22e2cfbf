# expect: exactly one of values or range
sweep:
  parameters:
    - path: plant.mass
      values: [1]
      range: {start: 0, stop: 1, num: 2}
