# expect: disturbance.seed: Input should be less than or equal to
name: big
disturbance:
  seed: 340282366920938463463374607431768211456
