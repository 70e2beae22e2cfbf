# expect: missing 'type'
trajectory:
  radius: 1
