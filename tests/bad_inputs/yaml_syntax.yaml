# expect: YAML error
a: [1, 2
b: 3
