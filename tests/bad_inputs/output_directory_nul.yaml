# expect: output.directory: contains a NUL byte (got 'res\x00ults')
name: x
output:
  directory: "res\0ults"
