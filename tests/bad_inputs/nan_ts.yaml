# expect: design.Ts: Input should be a finite number
design:
  Ts: .nan
