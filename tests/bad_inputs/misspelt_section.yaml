# expect: did you mean 'trajectory'
trajectroy:
  type: conic
