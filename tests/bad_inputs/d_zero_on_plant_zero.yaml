# expect: not observable
# D = 1 + z^-1 has its root at z = -1, the ZOH sampling zero of tau_psi -> psi
controller:
  disturbance_model: [1, 1]
