# expect: plant.mass: expected a number, got a boolean
plant:
  mass: true
