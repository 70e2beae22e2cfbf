# expect: give steps or duration, not both
design:
  steps: 10
  duration: 5
