# expect: altitude and w20
wind:
  enabled: true
