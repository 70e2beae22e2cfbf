# expect: a merge key '<<' takes an alias of a mapping or a list of them
name: x
base: &b 1
plant:
  <<: [*b]
