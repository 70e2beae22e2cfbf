# expect: design.Qo
design:
  Qo: [1, 1, 1]
