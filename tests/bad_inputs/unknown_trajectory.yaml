# expect: unknown trajectory type 'circle'
trajectory:
  type: circle
