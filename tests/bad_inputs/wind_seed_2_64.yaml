# expect: wind.seed: Input should be less than or equal to
name: big
wind:
  seed: 18446744073709551616
