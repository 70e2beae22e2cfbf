# expect: disturbance.intensity: expected 4 values, got 3
disturbance:
  intensity: [0.0, 1.0e-3, 1.0e-3]
