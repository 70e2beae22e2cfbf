# expect: plant.substeps: binary 5 in YAML 1.1 (dobc's loader) but a string in YAML 1.2
name: bin
plant:
  substeps: 0b101
