# expect: unknown key 'mass\x1b[31m'
name: x
plant:
  "mass\e[31m": 1
