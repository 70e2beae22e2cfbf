# expect: did you mean 'rmse_xyz'
expect:
  dobc:
    rmse_xzy: {max: 1}
