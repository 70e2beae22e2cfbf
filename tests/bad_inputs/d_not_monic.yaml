# expect: must be monic
controller:
  disturbance_model: [2, 1]
