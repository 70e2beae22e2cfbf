# expect: design.steps: Input should be less than or equal to 1000000
design:
  steps: 100000000
