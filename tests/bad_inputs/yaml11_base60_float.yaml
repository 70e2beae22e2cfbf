# expect: base-60 6000.5 in YAML 1.1 (dobc's loader) but a string in YAML 1.2
name: b60
design:
  duration: 1:40:0.5
