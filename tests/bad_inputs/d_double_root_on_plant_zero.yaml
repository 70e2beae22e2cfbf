# expect: not observable
# D = (1 + z^-1)^2: a double root at z = -1, where tau_psi -> psi has its ZOH sampling zero
controller:
  disturbance_model: [1, 2, 1]
