# expect: design.model.inertia.1
design:
  model:
    inertia: [0.0075, -0.0075, 0.013]
