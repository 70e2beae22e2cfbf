# expect: unknown trajectory type 'con\nic'
name: x
trajectory:
  type: "con\nic"
