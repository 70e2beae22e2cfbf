# expect: gamma >= 1
controller:
  disturbance_model: [1]
