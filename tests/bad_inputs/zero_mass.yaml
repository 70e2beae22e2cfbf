# expect: plant.mass: Input should be greater than 0
plant:
  mass: 0
