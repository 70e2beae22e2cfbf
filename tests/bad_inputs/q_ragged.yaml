# expect: a matrix needs rows of equal length
design:
  Q: [[1, 2], [3]]
