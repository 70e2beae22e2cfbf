# expect: unknown key 'pid'
expect:
  pid:
    rmse_xyz: {max: 1}
