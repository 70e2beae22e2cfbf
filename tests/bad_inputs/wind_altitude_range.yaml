# expect: wind.altitude
wind:
  enabled: true
  altitude: 1000
  w20: 3
