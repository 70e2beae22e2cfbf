# expect: :3: expect.pid: bounds for pid, which controllers ['dobc'] does not run
expect:
  pid:
    rmse_xyz: {max: 1}
