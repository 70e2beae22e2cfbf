# expect: output.directory: String should have at least 1 character (got '')
name: x
output:
  directory: ''
