# expect: plant.inertia.1: octal 9 in YAML 1.1
name: oct
plant:
  inertia: [0.0075, 011, 0.013]
