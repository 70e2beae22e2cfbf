# expect: sweep.seeds: disturbance.seed 9223372036854775800 + 10 seeds passes the largest seed
name: big
disturbance: {seed: 9223372036854775800}
sweep:
  parameters:
    - {path: plant.mass_scale, values: [1.0]}
  seeds: 10
