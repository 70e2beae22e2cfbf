# expect: unknown key 'zzzzzz'
plant:
  zzzzzz: 1
