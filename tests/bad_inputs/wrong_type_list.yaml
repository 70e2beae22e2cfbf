# expect: plant.inertia: expected 3 values, got 2
plant:
  inertia: [0.1, 0.1]
