# expect: a recursive alias
name: rec
plant: &p
  initial_state: {position: *p}
