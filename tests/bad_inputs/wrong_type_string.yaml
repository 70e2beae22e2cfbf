# expect: plant.mass: Input should be a valid number
plant:
  mass: heavy
