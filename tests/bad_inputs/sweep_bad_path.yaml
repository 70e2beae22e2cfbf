# expect: did you mean 'plant'
sweep:
  parameters:
    - path: plnt.mass
      values: [1]
