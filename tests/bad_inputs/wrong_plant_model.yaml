# expect: plant.model: Input should be 'linear' or 'nonlinear'
plant:
  model: quadratic
