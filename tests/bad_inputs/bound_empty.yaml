# expect: give min, max or both
expect:
  dobc:
    rmse_xyz: {}
