# expect: YAML error
plant:
  model: linear
   mass: 1
