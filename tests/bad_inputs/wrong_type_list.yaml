# expect: plant.inertia
plant:
  inertia: [0.1, 0.1]
