# expect: unknown key 'mpc'
expect:
  mpc:
    rmse_xyz: {max: 1}
