# expect: plant.inertia: expected a number, got a boolean
plant:
  inertia: [true, 0.0075, 0.013]
