# expect: name: String should match pattern
name: .
