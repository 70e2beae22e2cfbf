# expect: steps; at most 10000000
design:
  duration: 1.0e9
