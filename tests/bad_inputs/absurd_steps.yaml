# expect: design.steps: Input should be less than or equal to 10000000
design:
  steps: 100000000
