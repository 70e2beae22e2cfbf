# expect: did you mean 'mass_scale'
plant:
  mas_scale: 0.7
