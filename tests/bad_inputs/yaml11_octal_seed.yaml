# expect: disturbance.seed: octal 8 in YAML 1.1
name: oct
disturbance:
  seed: 010
