# expect: steps; at most 1000000
design:
  duration: 1.0e9
