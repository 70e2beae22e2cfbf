# expect: plant.mass: Input should be a finite number
plant:
  mass: .inf
