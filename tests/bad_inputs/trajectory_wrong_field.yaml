# expect: did you mean 'initial_radius'
trajectory:
  type: conic
  radius: 0.5
