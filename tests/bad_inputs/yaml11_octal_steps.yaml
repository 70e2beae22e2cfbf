# expect: design.steps: octal 100 in YAML 1.1 (dobc's loader) but decimal 144 in YAML 1.2
name: oct
design:
  steps: 0144
