# expect: plant.mass_scale: Input should be greater than 0
plant:
  mass_scale: -0.7
