# expect: disturbance.seed: Input should be less than or equal to 9223372036854775807
name: big
disturbance:
  seed: 9223372036854775808
