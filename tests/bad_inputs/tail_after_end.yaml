# expect: before the end of the flight
metrics:
  tail_start: 30
