# expect: a recursive alias
name: rec
plant:
  inertia: &a [0.1, *a, 0.1]
