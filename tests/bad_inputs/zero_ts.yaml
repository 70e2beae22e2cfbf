# expect: design.Ts: Input should be greater than 0
design:
  Ts: 0
