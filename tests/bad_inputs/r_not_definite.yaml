# expect: design.R: must be positive definite
design:
  R: -1
