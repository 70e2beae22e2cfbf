# expect: plant.mass_scale: give mass or mass_scale, not both
plant:
  mass: 0.4
  mass_scale: 0.7
