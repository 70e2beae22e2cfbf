# expect: greater than max
expect:
  dobc:
    rmse_xyz: {min: 2, max: 1}
