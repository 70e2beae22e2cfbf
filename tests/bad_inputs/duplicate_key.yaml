# expect: plant: duplicate key (first at line 2)
plant:
  mass_scale: 0.7
plant:
  mass_scale: 0.8
