# expect: design.Q: must be positive semidefinite
design:
  Q: [-1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
