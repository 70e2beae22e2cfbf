# expect: must be one of 'integrator'
controller:
  disturbance_model: sinusoid
