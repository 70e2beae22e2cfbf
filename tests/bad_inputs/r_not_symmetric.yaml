# expect: design.R: must be symmetric
design:
  R: [[1, 2, 0, 0], [3, 4, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
