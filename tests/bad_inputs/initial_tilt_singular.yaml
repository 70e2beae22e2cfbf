# expect: |phi| and |theta| must be below pi/2 rad
plant:
  initial_state:
    attitude: [0.0, 1.6, 0.0]
