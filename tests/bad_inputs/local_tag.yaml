# expect: only plain YAML is allowed: no tags that build objects
name: x
plant: !vehicle {mass: 1}
