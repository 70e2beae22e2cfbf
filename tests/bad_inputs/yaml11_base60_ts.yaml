# expect: design.Ts: base-60 100 in YAML 1.1
name: b60
design:
  Ts: 1:40
