# expect: 12 diagonal entries
design:
  Q: [1, 2]
