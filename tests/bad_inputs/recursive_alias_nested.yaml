# expect: alias *top is inside the node &top
name: rec
sweep: &top
  parameters:
    - {path: plant.mass, values: [*top]}
