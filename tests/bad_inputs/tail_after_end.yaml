# expect: metrics.tail_start: must be before the end of the flight
metrics:
  tail_start: 100
