# expect: did you mean 'mass'
plant:
  Mass: 1
